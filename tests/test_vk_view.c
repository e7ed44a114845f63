/* btf-view under Xvfb (started here with -displayfd) on the test machine's
 * Vulkan device (lavapipe), with the Khronos validation layer on (--validate:
 * any message fails the run):
 * - a scripted run (orbit, light drag, mode switches, a resize, the panel)
 *   whose screenshots match tests/golden/view/ under TOLERANCE.md's policy;
 * - the window manager's close (WM_DELETE_WINDOW, sent here through Xlib),
 *   a `close` step and SIGINT end it cleanly (0, 0, 130);
 * - without a display it says so, names btf-demo, and exits 1.
 * Skips (77) where Xvfb, a Vulkan device or the validation layer is missing.
 * BTF_GOLDEN_REGENERATE=1 rewrites the goldens from this run. */
#include "btf/btf_image.h"
#include "test_vk_common.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <X11/Xlib.h>
#include <X11/Xutil.h>

#ifndef BTF_VIEW_EXE
#error "BTF_VIEW_EXE must name btf-view"
#endif
#ifndef BTF_GOLDEN_DIR
#error "BTF_GOLDEN_DIR must name tests/golden"
#endif

/* TOLERANCE.md: per channel, on the 8-bit sRGB codes. */
#define GOLDEN_CODES 3
#define GOLDEN_SHARE 0.005

static struct {
    char *dir;
    char *dataset;
    char display[32];
    pid_t xvfb;
    int regenerate;
    const char *extra; /* one more option for the next run */
} fx;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void sleep_ms(int ms) {
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* Runs argv with DISPLAY (NULL: unset), stdout and stderr into files. */
static pid_t spawn(char *const argv[], const char *display, const char *out, const char *err) {
    pid_t pid = fork();
    if (pid != 0)
        return pid;
    if (display)
        setenv("DISPLAY", display, 1);
    else
        unsetenv("DISPLAY");
    unsetenv("WAYLAND_DISPLAY");
    int o = open(out, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    int e = open(err, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (o < 0 || e < 0)
        _exit(126);
    dup2(o, 1);
    dup2(e, 2);
    execv(argv[0], argv);
    _exit(127);
}

/* The exit status (128 + signal if killed by one), or -1 after timeout_s
 * (the process is then killed). */
static int wait_for(pid_t pid, double timeout_s) {
    double end = now_s() + timeout_s;
    for (;;) {
        int st = 0;
        pid_t r = waitpid(pid, &st, WNOHANG);
        if (r == pid)
            return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
        if (r < 0)
            return -2;
        if (now_s() > end) {
            kill(pid, SIGKILL);
            waitpid(pid, &st, 0);
            return -1;
        }
        sleep_ms(20);
    }
}

static char *slurp(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    char *buf = calloc(1, 1 << 20);
    if (buf)
        fread(buf, 1, (1 << 20) - 1, f);
    fclose(f);
    return buf;
}

static void print_file(const char *label, const char *path) {
    char *t = slurp(path);
    printf("---- %s (%s)\n%s", label, path, t ? t : "(none)\n");
    free(t);
}

/* The text a run wrote: TAG.out (stdout) or TAG.err (stderr) in the test folder. */
static char *run_output(const char *tag, const char *ext) {
    char name[96];
    snprintf(name, sizeof name, "%s.%s", tag, ext);
    char *path = btf_test_path(fx.dir, name);
    char *text = slurp(path);
    free(path);
    assert_non_null(text);
    return text;
}

static int in_path(const char *exe) {
    const char *p = getenv("PATH");
    char buf[4096];
    while (p && *p) {
        const char *c = strchr(p, ':');
        size_t n = c ? (size_t)(c - p) : strlen(p);
        snprintf(buf, sizeof buf, "%.*s/%s", (int)n, p, exe);
        if (access(buf, X_OK) == 0)
            return 1;
        p = c ? c + 1 : NULL;
    }
    return 0;
}

/* Xvfb on a free display (it writes the number to the pipe). */
static int start_xvfb(void) {
    int fds[2];
    if (pipe(fds) != 0)
        return 1;
    fx.xvfb = fork();
    if (fx.xvfb == 0) {
        close(fds[0]);
        char fd[16];
        snprintf(fd, sizeof fd, "%d", fds[1]);
        int devnull = open("/dev/null", O_WRONLY);
        dup2(devnull, 1);
        dup2(devnull, 2);
        execlp("Xvfb", "Xvfb", "-displayfd", fd, "-screen", "0", "1280x1024x24", "-nolisten", "tcp",
               (char *)NULL);
        _exit(127);
    }
    close(fds[1]);
    char num[16] = "";
    size_t len = 0;
    struct pollfd pf = {fds[0], POLLIN, 0};
    while (len < sizeof num - 1 && poll(&pf, 1, 15000) > 0) {
        ssize_t r = read(fds[0], num + len, 1);
        if (r <= 0 || num[len] == '\n')
            break;
        ++len;
    }
    close(fds[0]);
    num[len] = '\0';
    if (len == 0)
        return 1;
    snprintf(fx.display, sizeof fx.display, ":%s", num);
    printf("Xvfb on display %s\n", fx.display);
    return 0;
}

static int setup(void **state) {
    (void)state;
    if (!in_path("Xvfb")) {
        printf("vk_view: skipped: Xvfb is not installed (Debian's xvfb)\n");
        exit(77);
    }
    demo_gpu gpu;
    vk_test_gpu(&gpu, "vk_view"); /* skips without a device or the layer */
    demo_gpu_destroy(&gpu);
    fx.regenerate = getenv("BTF_GOLDEN_REGENERATE") != NULL;
    fx.dir = btf_test_dir("vk_view");
    assert_non_null(fx.dir);
    if (start_xvfb() != 0) {
        fprintf(stderr, "vk_view: Xvfb did not start\n");
        return 1;
    }
    /* The raw mode's measured images: a 16 x 16 synthetic wool BTF. */
    fx.dataset = btf_test_path(fx.dir, "wool16");
    char *argv[] = {(char *)btf_test_cli(),
                    "synth",
                    "--material",
                    "wool",
                    "--size",
                    "16",
                    "--out",
                    fx.dataset,
                    "--quiet",
                    NULL};
    char *o = btf_test_path(fx.dir, "synth.out"), *e = btf_test_path(fx.dir, "synth.err");
    int rc = wait_for(spawn(argv, NULL, o, e), 120);
    free(o);
    free(e);
    return rc == 0 ? 0 : 1;
}

static int teardown(void **state) {
    (void)state;
    if (fx.xvfb > 0) {
        kill(fx.xvfb, SIGTERM);
        waitpid(fx.xvfb, NULL, 0);
    }
    free(fx.dataset);
    free(fx.dir);
    return 0;
}

typedef struct png8 {
    int w, h;
    unsigned char *rgb;
} png8;

static int load_png(const char *path, png8 *out) {
    btf_image img;
    btf_error err;
    btf_image_load_info li = {.path = path, .colorspace = BTF_COLORSPACE_LINEAR};
    if (btf_image_load(&li, &img, &err) != BTF_OK)
        return 1;
    out->w = img.width;
    out->h = img.height;
    size_t n = (size_t)img.width * img.height * 3;
    out->rgb = malloc(n);
    for (size_t i = 0; out->rgb && i < n; ++i)
        out->rgb[i] = (unsigned char)lrintf(img.pixels[i] * 255.0f);
    btf_image_free(&img);
    return out->rgb ? 0 : 1;
}

/* Pixels of the box [x0,x1) x [y0,y1) whose worst channel differs by more than codes. */
static int count_over(const png8 *a, const png8 *b, int x0, int y0, int x1, int y1, int codes,
                      int *worst) {
    int over = 0;
    *worst = 0;
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) {
            size_t i = ((size_t)y * a->w + x) * 3;
            int w = 0;
            for (int c = 0; c < 3; ++c) {
                int d = abs((int)a->rgb[i + c] - (int)b->rgb[i + c]);
                w = d > w ? d : w;
            }
            over += w > codes;
            *worst = w > *worst ? w : *worst;
        }
    return over;
}

static char *shot_path(const char *name) {
    char file[256];
    snprintf(file, sizeof file, "%s.png", name);
    return btf_test_path(fx.dir, file);
}

/* A screenshot of the run against tests/golden/view/NAME.png. */
static void check_golden(const char *name, int w, int h) {
    char *path = shot_path(name);
    char golden[1024];
    snprintf(golden, sizeof golden, "%s/view/%s.png", BTF_GOLDEN_DIR, name);
    png8 got = {0}, want = {0};
    assert_int_equal(load_png(path, &got), 0);
    assert_int_equal(got.w, w);
    assert_int_equal(got.h, h);
    if (fx.regenerate) {
        char cmd[2200];
        snprintf(cmd, sizeof cmd, "cp '%s' '%s'", path, golden);
        assert_int_equal(system(cmd), 0);
        printf("  regenerated %s\n", golden);
    } else {
        if (load_png(golden, &want) != 0)
            fail_msg("%s missing: BTF_GOLDEN_REGENERATE=1 ctest -R vk_view", golden);
        assert_int_equal(want.w, w);
        assert_int_equal(want.h, h);
        int worst = 0;
        int over = count_over(&got, &want, 0, 0, w, h, GOLDEN_CODES, &worst);
        int allowed = (int)(GOLDEN_SHARE * w * h);
        printf("  %-18s golden: max %d codes, %d pixels over %d codes (allowed %d)\n", name, worst,
               over, GOLDEN_CODES, allowed);
        assert_true(over <= allowed);
    }
    free(got.rgb);
    free(want.rgb);
    free(path);
}

/* Share of pixels two screenshots differ in by more than 8 codes. */
static double share_changed(const char *a, const char *b) {
    char *pa = shot_path(a), *pb = shot_path(b);
    png8 x = {0}, y = {0};
    assert_int_equal(load_png(pa, &x), 0);
    assert_int_equal(load_png(pb, &y), 0);
    assert_int_equal(x.w, y.w);
    assert_int_equal(x.h, y.h);
    int worst = 0;
    double s = (double)count_over(&x, &y, 0, 0, x.w, x.h, 8, &worst) / ((double)x.w * x.h);
    free(x.rgb);
    free(y.rgb);
    free(pa);
    free(pb);
    return s;
}

static char *write_script(const char *name, const char *text) {
    char *path = btf_test_path(fx.dir, name);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
    return path;
}

/* Runs btf-view procedural --mesh MESH --validate ... --script SCRIPT
 * (MESH NULL: the default, the cushion); returns the exit status. */
/* What the test does once the run's file `ready.png` exists. */
typedef enum after_ready { NOTHING = 0, SEND_SIGINT, SEND_SIGTERM, SEND_DELETE_WINDOW } after_ready;

static void send_delete_window(void);

static int run_view_mesh(const char *mesh, const char *script_text, const char *tag,
                         const char *display, double timeout_s, after_ready after) {
    char name[64];
    snprintf(name, sizeof name, "%s.script", tag);
    char *script = write_script(name, script_text);
    snprintf(name, sizeof name, "%s.out", tag);
    char *out = btf_test_path(fx.dir, name);
    snprintf(name, sizeof name, "%s.err", tag);
    char *err = btf_test_path(fx.dir, name);
    char *argv[14] = {BTF_VIEW_EXE, "procedural", "--dataset", fx.dataset, "--validate",
                      "--size",     "320x240",    "--script",  script};
    int n = 9;
    if (mesh) {
        argv[n++] = "--mesh";
        argv[n++] = (char *)mesh;
    }
    if (fx.extra)
        argv[n++] = (char *)fx.extra;
    argv[n] = NULL;
    /* Screenshots are named relative to the working folder: the test's. */
    char cwd[4096];
    assert_non_null(getcwd(cwd, sizeof cwd));
    assert_int_equal(chdir(fx.dir), 0);
    pid_t pid = spawn(argv, display, out, err);
    assert_int_equal(chdir(cwd), 0);
    int rc;
    if (after != NOTHING) {
        /* The run is live once its first screenshot is written. */
        char *ready = shot_path("ready");
        unlink(ready);
        double end = now_s() + timeout_s;
        struct stat st;
        while (stat(ready, &st) != 0 && now_s() < end && waitpid(pid, NULL, WNOHANG) == 0)
            sleep_ms(20);
        assert_int_equal(stat(ready, &st), 0);
        sleep_ms(200);
        if (after == SEND_SIGINT || after == SEND_SIGTERM)
            kill(pid, after == SEND_SIGINT ? SIGINT : SIGTERM);
        else
            send_delete_window();
        free(ready);
    }
    rc = wait_for(pid, timeout_s);
    printf("btf-view (%s): exit %d\n", tag, rc);
    print_file("stdout", out);
    print_file("stderr", err);
    char *e = slurp(err);
    assert_non_null(e);
    if (display) /* the layer said nothing */
        assert_null(strstr(e, "validation"));
    free(e);
    free(script);
    free(out);
    free(err);
    return rc;
}

static int run_view(const char *script_text, const char *tag, const char *display, double timeout_s,
                    after_ready after) {
    return run_view_mesh("sphere", script_text, tag, display, timeout_s, after);
}

static void test_scripted(void **state) {
    (void)state;
    const char *script = "# orbit, light drag, mode switches, a resize, the panel\n"
                         "0 panel off\n"
                         "2 screenshot start.png\n"
                         "3 orbit 60 -30       # a left drag of 60 x -30 pixels\n"
                         "3 drag-light -80 40  # a right drag\n"
                         "5 screenshot orbit_light.png\n"
                         "6 mode lafortune\n"
                         "8 screenshot lafortune.png\n"
                         "9 mode raw\n"
                         "9 variant nearest-view on\n"
                         "11 screenshot raw.png\n"
                         "12 mode proposed\n"
                         "12 variant nearest-view off\n"
                         "12 resize 400 300\n"
                         "15 screenshot resized.png\n"
                         "16 panel on\n"
                         "18 screenshot panel.png\n"
                         "19 panel off\n"
                         "19 format float16   # a re-upload\n"
                         "19 filter nearest\n"
                         "19 variant exact on\n"
                         "21 screenshot nearest16.png\n"
                         "22 close\n";
    assert_int_equal(run_view(script, "scripted", fx.display, 240, NOTHING), 0);
    /* The resize went through a swapchain recreation (and the run ended at `close`). */
    char *o = run_output("scripted", "out");
    assert_non_null(strstr(o, "22 frames drawn"));
    assert_null(strstr(o, "recreated 0 times"));
    free(o);
    check_golden("start", 320, 240);
    check_golden("orbit_light", 320, 240);
    check_golden("lafortune", 320, 240);
    check_golden("raw", 320, 240);
    check_golden("resized", 400, 300);
    check_golden("nearest16", 400, 300);
    /* Each step changed the picture (a golden made from a run that ignored
     * them would fail here). */
    double orbit = share_changed("start", "orbit_light");
    double mode = share_changed("orbit_light", "lafortune");
    double raw = share_changed("orbit_light", "raw");
    double nearest = share_changed("resized", "nearest16");
    printf("  changed pixels: orbit + light %.3f, lafortune %.3f, raw %.3f, float16 + nearest "
           "texels + exact %.3f\n",
           orbit, mode, raw, nearest);
    assert_true(orbit > 0.05);
    assert_true(mode > 0.02);
    assert_true(raw > 0.02);
    assert_true(nearest > 0.01);
    /* The panel is drawn over the scene in the same pass: what changes when
     * it is shown is a box in the top left corner (ImGui's window, 300 pixels
     * wide at x = 8), the rest of the frame stays the scene's. */
    char *pa = shot_path("resized"), *pb = shot_path("panel");
    png8 a = {0}, b = {0};
    assert_int_equal(load_png(pa, &a), 0);
    assert_int_equal(load_png(pb, &b), 0);
    int x0 = a.w, y0 = a.h, x1 = -1, changed = 0;
    for (int y = 0; y < a.h; ++y)
        for (int x = 0; x < a.w; ++x) {
            int worst = 0;
            if (count_over(&a, &b, x, y, x + 1, y + 1, GOLDEN_CODES, &worst) == 0)
                continue;
            ++changed;
            x0 = x < x0 ? x : x0;
            y0 = y < y0 ? y : y0;
            x1 = x > x1 ? x : x1;
        }
    printf("  panel: %d pixels changed, from (%d, %d) to x = %d\n", changed, x0, y0, x1);
    assert_true(changed > 20000);
    assert_true(x0 <= 12 && y0 <= 12);
    assert_true(x1 < 8 + 300 + 4);
    free(a.rgb);
    free(b.rgb);
    free(pa);
    free(pb);
}

/* The default mesh: btfkit's cushion (tests/data/meshes/cushion.gltf), 3 x 3 tiles. */
static void test_cushion(void **state) {
    (void)state;
    const char *script = "0 panel off\n"
                         "0 camera 50 90\n"
                         "2 screenshot cushion.png\n"
                         "3 close\n";
    assert_int_equal(run_view_mesh(NULL, script, "cushion", fx.display, 120, NOTHING), 0);
    check_golden("cushion", 320, 240);
}

/* A mesh without UVs: refused with its name, before any window. */
static void test_bad_mesh(void **state) {
    (void)state;
    char mesh[1024];
    snprintf(mesh, sizeof mesh, "%s/meshes/bad_no_uvs.obj", getenv("BTF_TEST_DATA"));
    assert_int_equal(run_view_mesh(mesh, "1 close\n", "badmesh", fx.display, 60, NOTHING), 1);
    char *e = run_output("badmesh", "err");
    assert_non_null(strstr(e, "bad_no_uvs.obj"));
    free(e);
}

static void test_close(void **state) {
    (void)state;
    /* No --frames: only the close step ends it. */
    /* --no-vsync: MAILBOX or IMMEDIATE where the surface offers them. */
    double t0 = now_s();
    fx.extra = "--no-vsync";
    int rc = run_view("1 close\n", "close", fx.display, 120, NOTHING);
    fx.extra = NULL;
    assert_int_equal(rc, 0);
    printf("  closed after %.1f s\n", now_s() - t0);
    char *o = run_output("close", "out");
    assert_true(strstr(o, "mailbox") || strstr(o, "immediate") ||
                strstr(o, "neither MAILBOX nor IMMEDIATE"));
    free(o);
}

/* The window whose WM_NAME starts with "btf-view" below w, or 0. */
static Window find_viewer(Display *d, Window w) {
    char *name = NULL;
    if (XFetchName(d, w, &name) && name) {
        int match = !strncmp(name, "btf-view", 8);
        XFree(name);
        if (match)
            return w;
    }
    Window root, parent, *kids = NULL, found = 0;
    unsigned n = 0;
    if (!XQueryTree(d, w, &root, &parent, &kids, &n))
        return 0;
    for (unsigned i = 0; i < n && !found; ++i)
        found = find_viewer(d, kids[i]);
    if (kids)
        XFree(kids);
    return found;
}

/* What a window manager sends when the close button is pressed. */
static void send_delete_window(void) {
    Display *d = XOpenDisplay(fx.display);
    assert_non_null(d);
    Window w = find_viewer(d, DefaultRootWindow(d));
    assert_true(w != 0);
    XEvent ev;
    memset(&ev, 0, sizeof ev);
    ev.xclient.type = ClientMessage;
    ev.xclient.window = w;
    ev.xclient.message_type = XInternAtom(d, "WM_PROTOCOLS", False);
    ev.xclient.format = 32;
    ev.xclient.data.l[0] = (long)XInternAtom(d, "WM_DELETE_WINDOW", False);
    ev.xclient.data.l[1] = CurrentTime;
    XSendEvent(d, w, False, NoEventMask, &ev);
    XFlush(d);
    XCloseDisplay(d);
}

/* The close button: the viewer runs until the window manager's close. */
static void test_window_close(void **state) {
    (void)state;
    int rc = run_view("1 screenshot ready.png\n", "wmclose", fx.display, 120, SEND_DELETE_WINDOW);
    assert_int_equal(rc, 0);
}

static void test_sigint(void **state) {
    (void)state;
    /* Runs until interrupted: SIGINT (then SIGTERM) once the first screenshot is out. */
    int rc = run_view("1 screenshot ready.png\n", "sigint", fx.display, 120, SEND_SIGINT);
    assert_int_equal(rc, 130);
    /* SIGTERM: the same shutdown, 128 + 15. */
    rc = run_view("1 screenshot ready.png\n", "sigterm", fx.display, 120, SEND_SIGTERM);
    assert_int_equal(rc, 143);
}

static void test_no_display(void **state) {
    (void)state;
    assert_int_equal(run_view("1 close\n", "nodisplay", NULL, 60, NOTHING), 1);
    char *e = run_output("nodisplay", "err");
    assert_non_null(strstr(e, "no display"));
    assert_non_null(strstr(e, "btf-demo"));
    free(e);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_no_display), cmocka_unit_test(test_scripted),
        cmocka_unit_test(test_cushion),    cmocka_unit_test(test_bad_mesh),
        cmocka_unit_test(test_close),      cmocka_unit_test(test_window_close),
        cmocka_unit_test(test_sigint),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
