/* btf-view: the interactive viewer. A GLFW window with a Vulkan swapchain;
 * the material drawn through libbtf_vk into subpass 0 of the viewer's render
 * pass (linear radiance into an HDR attachment, with depth), then subpass 1
 * tone-maps that attachment into the swapchain image (the tone map of
 * btf-demo's PNGs) and Dear ImGui draws its panel over it: one render pass,
 * as an engine with a UI has. Internal to demo/. */
#ifndef BTF_VIEW_H
#define BTF_VIEW_H

#include "demo_app.h"

#include <signal.h>

struct GLFWwindow;

#define VIEW_FRAMES_IN_FLIGHT 2
#define VIEW_MAX_IMAGES       8
#define VIEW_HDR_FORMAT       VK_FORMAT_R16G16B16A16_SFLOAT
#define VIEW_DEPTH_FORMAT     VK_FORMAT_D32_SFLOAT

/* ---- the window's Vulkan objects (view_vk.c) ---- */

typedef struct view_frame {
    VkCommandBuffer cmd;
    VkFence fence;
    VkSemaphore acquired;
} view_frame;

typedef struct view_vk {
    demo_gpu gpu; /* instance, device, queue, memory (filled by view_vk_create) */
    VkSurfaceKHR surface;
    VkSurfaceFormatKHR surface_format;
    int manual_srgb; /* the swapchain format is UNORM: the tone-map shader encodes */
    VkPresentModeKHR present_mode;
    VkSwapchainKHR swapchain;
    VkExtent2D extent;
    uint32_t n_images, min_images;
    VkImage images[VIEW_MAX_IMAGES];
    VkImageView views[VIEW_MAX_IMAGES];
    VkFramebuffer framebuffers[VIEW_MAX_IMAGES];
    VkSemaphore rendered[VIEW_MAX_IMAGES]; /* per swapchain image */
    int can_copy;                          /* swapchain images allow TRANSFER_SRC */
    /* the HDR colour and depth attachments of subpass 0 */
    VkImage hdr, depth;
    VkDeviceMemory hdr_memory, depth_memory;
    VkImageView hdr_view, depth_view;
    VkRenderPass pass;
    /* subpass 1: the tone map of the HDR attachment (an input attachment) */
    VkDescriptorSetLayout tone_set_layout;
    VkPipelineLayout tone_layout;
    VkPipeline tone_pipeline;
    VkDescriptorPool tone_pool;
    VkDescriptorSet tone_set;
    VkDescriptorPool ui_pool; /* for ImGui's Vulkan backend */
    VkCommandPool pool;
    view_frame frames[VIEW_FRAMES_IN_FLIGHT];
    uint32_t frame; /* index into frames */
    demo_buffer readback;
    int recreations; /* swapchain recreations so far */
} view_vk;

typedef struct view_vk_info {
    struct GLFWwindow *window;
    int validation;
    int vsync; /* FIFO; 0: MAILBOX, else IMMEDIATE, else FIFO */
    const char *device_name;
} view_vk_info;

/* 0 on success, 1 with gpu.error set. */
int view_vk_create(const view_vk_info *info, view_vk *vk);
void view_vk_destroy(view_vk *vk);
/* Recreates the swapchain and what depends on its size for the window's
 * framebuffer size (the caller waits while that is 0 x 0). */
int view_vk_recreate(view_vk *vk, int width, int height);
const char *view_present_mode_name(VkPresentModeKHR mode);

/* Per frame: wait for the frame slot, acquire (1: the swapchain is out of
 * date, recreate and try again; -1 error), record via the callbacks,
 * present (1: out of date or suboptimal afterwards). */
typedef struct view_record {
    int (*scene)(void *user, VkCommandBuffer cmd);    /* subpass 0 */
    void (*overlay)(void *user, VkCommandBuffer cmd); /* subpass 1, after the tone map */
    void *user;
} view_record;
int view_vk_begin_frame(view_vk *vk, uint32_t *image);
/* Waits until the previous frames are done (before rewriting a buffer they read). */
int view_vk_wait_frames(view_vk *vk);
/* `shot` != NULL: the presented image is read back into shot (w * h * 3
 * bytes of sRGB RGB, top row first) after the frame completes. */
int view_vk_end_frame(view_vk *vk, uint32_t image, const view_record *rec, unsigned char *shot);

/* ---- the scene state the panel, the keys, the mouse and the script change ---- */

typedef struct view_state {
    float cam_dir[3]; /* unit, from the target to the camera */
    float cam_dist;
    float target[3];
    float light_dir[3]; /* unit, towards the light */
    int point_light;    /* 1: a point light at light_dist along light_dir */
    float light_dist;
    demo_mode mode;
    uint32_t variant; /* NEAREST_VIEW | NEAREST_LIGHT | EXACT */
    btf_vk_param_format format;
    btf_vk_filter filter;
    int panel; /* show the ImGui panel */
    int have_dataset;
    /* pending changes the main loop applies between frames */
    int material_dirty; /* format or filter changed: re-upload */
    int want_close;
    /* readout */
    double frame_ms;
    VkDeviceSize device_bytes;
    const char *device_name;
    const char *present_mode;
    const char *material_name;
    const char *mesh_name;
    VkExtent2D extent;
    char status[600]; /* the last error of a switch (e.g. raw without a dataset) */
} view_state;

void view_state_reset_camera(view_state *s);
/* Mouse drags in pixels (the script's `drag` steps take the same path). */
void view_orbit(view_state *s, float dx, float dy);
void view_pan(view_state *s, float dx, float dy, float height_px);
void view_zoom(view_state *s, float scroll);
void view_drag_light(view_state *s, float dx, float dy);
/* The variant name ("full", "nearest-view+exact", ...). */
void view_variant_name(uint32_t variant, demo_mode mode, char *buf, size_t cap);

/* ---- the panel (view_ui.cpp, Dear ImGui) ---- */

int view_ui_create(struct GLFWwindow *window, view_vk *vk);
void view_ui_destroy(void);
/* Builds this frame's panel from s (and writes what the user changed back). */
void view_ui_frame(view_state *s);
void view_ui_record(VkCommandBuffer cmd);
void view_ui_set_min_images(uint32_t n);
int view_ui_wants_mouse(void);
int view_ui_wants_keyboard(void);

/* ---- the script (view_script.c) ---- */

typedef enum view_step_kind {
    VIEW_STEP_CAMERA,   /* camera THETA PHI [DIST] */
    VIEW_STEP_ORBIT,    /* orbit DX DY (pixels, as a left drag) */
    VIEW_STEP_PAN,      /* pan DX DY (pixels, as a middle drag) */
    VIEW_STEP_ZOOM,     /* zoom CLICKS (as the wheel) */
    VIEW_STEP_LIGHT,    /* light THETA PHI */
    VIEW_STEP_DRAG,     /* drag-light DX DY (pixels, as a right drag) */
    VIEW_STEP_POINT,    /* point on|off [DIST] */
    VIEW_STEP_MODE,     /* mode proposed|lafortune|raw */
    VIEW_STEP_VARIANT,  /* variant nearest-view|nearest-light|exact on|off */
    VIEW_STEP_FORMAT,   /* format float32|float16|unorm8 */
    VIEW_STEP_FILTER,   /* filter trilinear|nearest */
    VIEW_STEP_PANEL,    /* panel on|off */
    VIEW_STEP_RESIZE,   /* resize W H */
    VIEW_STEP_MINIMISE, /* minimise / restore */
    VIEW_STEP_RESTORE,
    VIEW_STEP_SCREENSHOT, /* screenshot FILE.png */
    VIEW_STEP_CLOSE,      /* close (as the window's close button) */
} view_step_kind;

typedef struct view_step {
    int frame;
    int line;
    view_step_kind kind;
    float a, b, c;
    int on;
    char name[512];
} view_step;

typedef struct view_script {
    view_step *steps;
    int n;
} view_script;

/* 0, or 1 after printing "FILE:LINE: ..." to stderr. */
int view_script_load(const char *path, view_script *out);
void view_script_free(view_script *s);

#endif
