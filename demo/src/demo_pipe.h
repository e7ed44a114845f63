/* btf-demo's own pipelines, beside libbtf_vk's: the plain one-texture
 * Lambert shader that is the benchmark's floor, and the raw-data renderer
 * (--mode raw) that shows the measured images themselves. Both draw the
 * same btf_vk_vertex meshes from the same btf_vk_draw_info as the library,
 * inside the demo target's render pass. */
#ifndef BTF_DEMO_PIPE_H
#define BTF_DEMO_PIPE_H

#include "demo_gpu.h"

#include "btf/btf_interp.h"

typedef struct demo_pipe {
    VkDescriptorSetLayout set_layout;
    VkPipelineLayout layout;
    VkPipeline pipeline;
    VkDescriptorPool pool;
    VkDescriptorSet set;
    VkSampler sampler;
    VkImage image;
    VkDeviceMemory image_memory;
    VkImageView view;
    demo_buffer ubo;
    demo_buffer tables;        /* raw only: slots + lookup tables */
    VkDeviceSize device_bytes; /* image + buffers */
    int layers;                /* raw: uploaded views */
} demo_pipe;

/* The Lambert floor: albedo (width x height linear RGB, row 0 on top),
 * bilinear, repeated. */
int demo_lambert_create(demo_gpu *gpu, VkRenderPass pass, int width, int height,
                        const float *albedo_rgb, demo_pipe *out);

typedef struct demo_raw_info {
    const char *dataset; /* dataset folder (btf_dataset_open) */
    const int *views;    /* views to upload, NULL: all */
    int n_views;
    int table_size;   /* 0: BTF_INTERP_DEFAULT_TABLE (as libbtf_vk) */
    int view_interp;  /* 0: nearest view only */
    int light_interp; /* 0: nearest light only */
    int threads;      /* image decoding */
    /* the material drawn beside it: the dataset must be the one it was
     * fitted from (size, counts, the image files it records) unless
     * any_dataset is set */
    const btf_material *material;
    const char *material_path;
    int any_dataset;
} demo_raw_info;

/* Loads the dataset's images of the chosen views into one 2D array image
 * (R8G8B8A8_SRGB: the 8-bit sRGB codes of the source images; one layer a
 * view, its lights as an atlas of cells) and the view and light lookup
 * tables of btf_interp.h over the dataset's directions (the lights of view
 * 0). Errors go to gpu->error. */
int demo_raw_create(demo_gpu *gpu, VkRenderPass pass, const demo_raw_info *info, demo_pipe *out);

/* Writes the draw's uniforms (matrices, camera, lights, tiling). Call
 * before recording; the previous frame must be finished (the demo waits on
 * each frame's fence). */
int demo_pipe_update(demo_gpu *gpu, demo_pipe *pipe, const btf_vk_draw_info *draw);
/* Binds and draws (viewport and scissor are the caller's, as for libbtf_vk). */
void demo_pipe_record(const demo_pipe *pipe, VkCommandBuffer cmd, const btf_vk_draw_info *draw);
void demo_pipe_destroy(demo_gpu *gpu, demo_pipe *pipe);

#endif
