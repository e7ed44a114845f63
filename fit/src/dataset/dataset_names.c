/* Angles from UBO2003 / UTIA file and folder names. The names are the only
 * trustworthy source: where light and camera coincide some datasets move the
 * light, so the index of an image says nothing reliable about its angles. */
#include "dataset/dataset_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

#define MAX_TOKENS 16
#define MAX_TOKEN  64

enum { KEY_TL, KEY_PL, KEY_TV, KEY_PV, KEY_COUNT };
static const char *const key_names[KEY_COUNT] = {"tl", "pl", "tv", "pv"};

static void say(char *why, size_t cap, const char *fmt, const char *a, const char *b) {
    if (why && cap)
        snprintf(why, cap, fmt, a, b);
}

static int key_of(const char *tok) {
    if (strlen(tok) < 2)
        return -1;
    for (int k = 0; k < KEY_COUNT; k++)
        if (!strncasecmp(tok, key_names[k], 2))
            return k;
    return -1;
}

static bool all_digits(const char *s) {
    if (!*s)
        return false;
    for (; *s; s++)
        if (*s < '0' || *s > '9')
            return false;
    return true;
}

/* digits, optionally '.' digits; locale-independent and strict so that
 * "0x5", "1e3" or "15deg" are refused rather than half-read. */
static bool parse_angle(const char *s, float *out) {
    double v = 0.0;
    int digits = 0;
    while (*s >= '0' && *s <= '9') {
        if (++digits > 6)
            return false;
        v = v * 10.0 + (*s++ - '0');
    }
    if (digits == 0)
        return false;
    if (*s == '.') {
        s++;
        double scale = 0.1;
        int frac = 0;
        while (*s >= '0' && *s <= '9') {
            if (++frac > 6)
                return false;
            v += scale * (*s++ - '0');
            scale *= 0.1;
        }
        if (frac == 0)
            return false;
    }
    if (*s != '\0')
        return false;
    *out = (float)v;
    return true;
}

static float norm_phi(float phi) {
    float p = fmodf(phi, 360.0f);
    return p < 0.0f ? p + 360.0f : p;
}

/* Splits `stem` at '_' and ' ' (runs count as one separator) and keeps the
 * last MAX_TOKENS tokens: the angle tokens are read from the end of the name,
 * and what comes before them (a material's name, an index) can be of any
 * length. A token too long for MAX_TOKEN is kept shortened with `long_tok`
 * set: it can only be part of that prefix. Returns the tokens kept. */
static int tokenize(const char *stem, size_t len, char tokens[MAX_TOKENS][MAX_TOKEN],
                    bool long_tok[MAX_TOKENS], bool *spaces) {
    int n = 0;
    size_t i = 0;
    *spaces = false;
    while (i < len) {
        while (i < len && (stem[i] == '_' || stem[i] == ' ')) {
            if (stem[i] == ' ')
                *spaces = true;
            i++;
        }
        if (i >= len)
            break;
        size_t start = i;
        while (i < len && stem[i] != '_' && stem[i] != ' ')
            i++;
        if (n == MAX_TOKENS) { /* drop the oldest: it is prefix */
            memmove(tokens[0], tokens[1], sizeof tokens[0] * (MAX_TOKENS - 1));
            memmove(long_tok, long_tok + 1, sizeof long_tok[0] * (MAX_TOKENS - 1));
            n--;
        }
        size_t l = i - start;
        long_tok[n] = l >= MAX_TOKEN;
        if (l >= MAX_TOKEN)
            l = MAX_TOKEN - 1;
        memcpy(tokens[n], stem + start, l);
        tokens[n][l] = '\0';
        n++;
    }
    return n;
}

/* Reads "tl.. pl.. tv.. pv.." style tokens at the END of the name, in any
 * order; `need` is a mask of the keys that must be present (each once).
 * Whatever comes before them is accepted (the Bonn tools read the angles from
 * the end too: "WoolPKNT008_00000_tl000_pl000_tv000_pv000.jpg"); with
 * `index_ok` a 1-6 digit token just before them is the image's index. */
static btf__name_status parse_keys(const char *what, const char *stem, size_t len, unsigned need,
                                   bool index_ok, float vals[KEY_COUNT], int *index, bool *spaces,
                                   char *why, size_t cap) {
    char tokens[MAX_TOKENS][MAX_TOKEN];
    bool long_tok[MAX_TOKENS];
    int n = tokenize(stem, len, tokens, long_tok, spaces);
    int keyed = 0, need_count = 0;
    for (int i = 0; i < n; i++)
        if (!long_tok[i] && key_of(tokens[i]) >= 0)
            keyed++;
    for (int k = 0; k < KEY_COUNT; k++)
        need_count += (need >> k) & 1u;
    /* One token like "plot" is not a claim to be a UBO name; two or more are. */
    if (keyed < 2)
        return BTF__NAME_NO_MATCH;
    /* the angle tokens: the trailing run of keyed tokens, at most need_count */
    int first = n;
    while (first > 0 && n - first < need_count && !long_tok[first - 1] &&
           key_of(tokens[first - 1]) >= 0)
        first--;
    if (first == n) {
        say(why, cap,
            "%s: unexpected part '%s' at the end (expected the angles last: tl, pl, tv, pv and "
            "a number each)",
            what, tokens[n - 1]);
        return BTF__NAME_BAD;
    }
    if (n - first < need_count) {
        /* keyed tokens before a part that is not one: the angles are not
         * all at the end */
        for (int i = first - 1; i >= 0; i--)
            if (!long_tok[i] && key_of(tokens[i]) >= 0 && i + 1 < first) {
                say(why, cap,
                    "%s: unexpected part '%s' among the angles (expected tl, pl, tv, pv and a "
                    "number each, at the end of the name)",
                    what, tokens[i + 1]);
                return BTF__NAME_BAD;
            }
    }
    unsigned seen = 0;
    *index = -1;
    if (index_ok && first > 0 && !long_tok[first - 1] && all_digits(tokens[first - 1]) &&
        strlen(tokens[first - 1]) <= 6) {
        int v = 0;
        for (const char *p = tokens[first - 1]; *p; p++)
            v = v * 10 + (*p - '0');
        *index = v;
    }
    for (int i = first; i < n; i++) {
        const char *tok = tokens[i];
        int k = key_of(tok);
        if (!(need & (1u << k))) {
            say(why, cap, "%s: unexpected part '%s'", what, tok);
            return BTF__NAME_BAD;
        }
        if (seen & (1u << k)) {
            say(why, cap, "%s: '%s' appears twice", what, key_names[k]);
            return BTF__NAME_BAD;
        }
        if (!parse_angle(tok + 2, &vals[k])) {
            say(why, cap, "%s: cannot read the angle in '%s' (expected digits, e.g. tl015)", what,
                tok);
            return BTF__NAME_BAD;
        }
        seen |= 1u << k;
    }
    for (int k = 0; k < KEY_COUNT; k++)
        if ((need & (1u << k)) && !(seen & (1u << k))) {
            say(why, cap, "%s: no '%s' angle", what, key_names[k]);
            return BTF__NAME_BAD;
        }
    for (int k = 0; k < KEY_COUNT; k++) {
        if (!(need & (1u << k)))
            continue;
        bool is_theta = (k == KEY_TL || k == KEY_TV);
        if (is_theta && vals[k] > 90.0f) {
            char num[32];
            snprintf(num, sizeof num, "%s%g", key_names[k], (double)vals[k]);
            say(why, cap, "%s: polar angle '%s' is beyond 90 degrees", what, num);
            return BTF__NAME_BAD;
        }
        if (!is_theta)
            vals[k] = norm_phi(vals[k]);
    }
    return BTF__NAME_OK;
}

static btf_image_format format_of_ext(const char *ext) {
    if (!strcasecmp(ext, "png"))
        return BTF_IMAGE_FORMAT_PNG;
    if (!strcasecmp(ext, "jpg") || !strcasecmp(ext, "jpeg"))
        return BTF_IMAGE_FORMAT_JPEG;
    if (!strcasecmp(ext, "exr"))
        return BTF_IMAGE_FORMAT_EXR;
    return BTF_IMAGE_FORMAT_UNKNOWN;
}

btf__name_status btf__parse_ubo_name(const char *name, btf__ubo_name *out, char *why,
                                     size_t why_cap) {
    const char *dot = strrchr(name, '.');
    if (!dot || dot == name)
        return BTF__NAME_NO_MATCH;
    btf_image_format fmt = format_of_ext(dot + 1);
    if (fmt == BTF_IMAGE_FORMAT_UNKNOWN)
        return BTF__NAME_NO_MATCH;
    float vals[KEY_COUNT] = {0};
    btf__ubo_name r;
    memset(&r, 0, sizeof r);
    btf__name_status st = parse_keys(name, name, (size_t)(dot - name), 0xFu, true, vals, &r.index,
                                     &r.spaces, why, why_cap);
    if (st != BTF__NAME_OK)
        return st;
    r.tl = vals[KEY_TL];
    r.pl = vals[KEY_PL];
    r.tv = vals[KEY_TV];
    r.pv = vals[KEY_PV];
    r.format = fmt;
    *out = r;
    return BTF__NAME_OK;
}

btf__name_status btf__parse_view_folder(const char *name, float *tv, float *pv, char *why,
                                        size_t why_cap) {
    float vals[KEY_COUNT] = {0};
    int index;
    bool spaces;
    unsigned need = (1u << KEY_TV) | (1u << KEY_PV);
    btf__name_status st =
        parse_keys(name, name, strlen(name), need, false, vals, &index, &spaces, why, why_cap);
    if (st != BTF__NAME_OK)
        return st;
    *tv = vals[KEY_TV];
    *pv = vals[KEY_PV];
    return BTF__NAME_OK;
}
