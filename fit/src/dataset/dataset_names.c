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

/* Splits `stem` at '_' and ' ' (runs count as one separator). Returns the
 * token count, or -1 when there are too many or one is too long. */
static int tokenize(const char *stem, size_t len, char tokens[MAX_TOKENS][MAX_TOKEN],
                    bool *spaces) {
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
        if (n >= MAX_TOKENS || i - start >= MAX_TOKEN)
            return -1;
        memcpy(tokens[n], stem + start, i - start);
        tokens[n][i - start] = '\0';
        n++;
    }
    return n;
}

/* Reads "tl.. pl.. tv.. pv.." style tokens; `need` is a mask of the keys that
 * must be present (each at most once), `index_ok` allows a leading index. */
static btf__name_status parse_keys(const char *what, const char *stem, size_t len, unsigned need,
                                   bool index_ok, float vals[KEY_COUNT], int *index, bool *spaces,
                                   char *why, size_t cap) {
    char tokens[MAX_TOKENS][MAX_TOKEN];
    int n = tokenize(stem, len, tokens, spaces);
    if (n < 0)
        return BTF__NAME_NO_MATCH;
    int keyed = 0;
    for (int i = 0; i < n; i++)
        if (key_of(tokens[i]) >= 0)
            keyed++;
    /* One token like "plot" is not a claim to be a UBO name; two or more are. */
    if (keyed < 2)
        return BTF__NAME_NO_MATCH;
    unsigned seen = 0;
    *index = -1;
    for (int i = 0; i < n; i++) {
        const char *tok = tokens[i];
        int k = key_of(tok);
        if (k < 0) {
            if (i == 0 && index_ok && all_digits(tok) && strlen(tok) <= 6) {
                int v = 0;
                for (const char *p = tok; *p; p++)
                    v = v * 10 + (*p - '0');
                *index = v;
                continue;
            }
            say(why, cap, "%s: unexpected part '%s' (expected tl, pl, tv, pv and a number each)",
                what, tok);
            return BTF__NAME_BAD;
        }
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
