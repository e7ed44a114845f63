/* libbtf_vk draw recording: per-draw uniforms into the ring, then bind and draw. */
#include "vk_internal.h"

#include <math.h>
#include <string.h>

void btf_vk_frame_begin(btf_vk_context *ctx) {
    if (!ctx)
        return;
    ctx->ring_frame = (ctx->ring_frame + 1) % ctx->info.frames_in_flight;
    ctx->ring_draws = 0;
}

/* Inverse transpose of the upper 3x3 of a column-major 4x4, as a 4x4. */
static bool normal_matrix(const float *m, float *out) {
    double a[3][3];
    for (int c = 0; c < 3; c++) {
        for (int r = 0; r < 3; r++)
            a[r][c] = m[4 * c + r];
    }
    double cof[3][3];
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
            cof[r][c] = a[r1][c1] * a[r2][c2] - a[r1][c2] * a[r2][c1];
        }
    }
    double det = a[0][0] * cof[0][0] + a[0][1] * cof[0][1] + a[0][2] * cof[0][2];
    double scale = fabs(a[0][0]) + fabs(a[1][1]) + fabs(a[2][2]) + fabs(a[0][1]) + fabs(a[1][0]);
    if (!isfinite(det) || fabs(det) <= 1e-12 * scale * scale * scale || fabs(det) == 0.0)
        return false;
    /* (A^-1)^T = cof / det. */
    memset(out, 0, 16 * sizeof *out);
    for (int c = 0; c < 3; c++) {
        for (int r = 0; r < 3; r++)
            out[4 * c + r] = (float)(cof[r][c] / det);
    }
    out[15] = 1.0f;
    return true;
}

static bool finite_n(const float *v, int n) {
    for (int i = 0; i < n; i++) {
        if (!isfinite(v[i]))
            return false;
    }
    return true;
}

btf_vk_result btf_vk_cmd_draw(btf_vk_context *ctx, VkCommandBuffer cmd,
                              const btf_vk_material *material, const btf_vk_draw_info *info) {
    if (!ctx)
        return BTF_VK_ERROR_INVALID_ARGUMENT;
    if (!cmd || !material || !info || !info->vertex_buffer)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_cmd_draw: command buffer, material, info and vertex buffer "
                            "are required");
    if (info->light_count > BTF_VK_MAX_LIGHTS || (info->light_count > 0 && !info->lights))
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_cmd_draw: %u lights (at most %d)", info->light_count,
                            BTF_VK_MAX_LIGHTS);
    if (info->variant & ~(uint32_t)BTF_VK_VARIANT_ALL)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_cmd_draw: unknown variant flags 0x%x", info->variant);
    if (info->index_buffer && info->index_type != VK_INDEX_TYPE_UINT16 &&
        info->index_type != VK_INDEX_TYPE_UINT32)
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT, "btf_vk_cmd_draw: index type %d",
                            (int)info->index_type);
    if (!finite_n(info->clip_from_object, 16) || !finite_n(info->world_from_object, 16) ||
        !finite_n(info->camera_position, 3) || !finite_n(info->uv_scale, 2) ||
        !finite_n(info->uv_offset, 2))
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_cmd_draw: non-finite matrix, camera or uv transform");
    if (ctx->ring_draws >= ctx->info.max_draws_per_frame)
        return btf_vk__fail(ctx, BTF_VK_ERROR_LIMIT,
                            "btf_vk_cmd_draw: more than max_draws_per_frame = %u draws since "
                            "btf_vk_frame_begin",
                            ctx->info.max_draws_per_frame);

    btf_vk__draw_ubo ubo;
    memset(&ubo, 0, sizeof ubo);
    memcpy(ubo.clip_from_object, info->clip_from_object, sizeof ubo.clip_from_object);
    memcpy(ubo.world_from_object, info->world_from_object, sizeof ubo.world_from_object);
    if (!normal_matrix(info->world_from_object, ubo.normal_from_object))
        return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                            "btf_vk_cmd_draw: world_from_object is singular");
    memcpy(ubo.camera_position, info->camera_position, 3 * sizeof(float));
    bool unit = info->uv_scale[0] == 0.0f && info->uv_scale[1] == 0.0f;
    ubo.uv_transform[0] = unit ? 1.0f : info->uv_scale[0];
    ubo.uv_transform[1] = unit ? 1.0f : info->uv_scale[1];
    ubo.uv_transform[2] = info->uv_offset[0];
    ubo.uv_transform[3] = info->uv_offset[1];
    ubo.counts[0] = (int32_t)info->light_count;
    for (uint32_t i = 0; i < info->light_count; i++) {
        const btf_vk_light *l = &info->lights[i];
        if ((l->type != BTF_VK_LIGHT_DIRECTIONAL && l->type != BTF_VK_LIGHT_POINT) ||
            !finite_n(l->position, 3) || !finite_n(l->intensity, 3))
            return btf_vk__fail(ctx, BTF_VK_ERROR_INVALID_ARGUMENT,
                                "btf_vk_cmd_draw: light %u has an unknown type or non-finite "
                                "values",
                                i);
        memcpy(ubo.lights[i].position, l->position, 3 * sizeof(float));
        ubo.lights[i].position[3] = l->type == BTF_VK_LIGHT_POINT ? 1.0f : 0.0f;
        memcpy(ubo.lights[i].intensity, l->intensity, 3 * sizeof(float));
    }

    VkPipeline pipeline;
    btf_vk_result r = btf_vk__pipeline_get(ctx, material, info->variant, &pipeline);
    if (r != BTF_VK_SUCCESS)
        return r;

    VkDeviceSize slot =
        (VkDeviceSize)ctx->ring_frame * ctx->info.max_draws_per_frame + ctx->ring_draws;
    VkDeviceSize offset = slot * ctx->ring_slot_bytes;
    memcpy(ctx->ring_mapped + offset, &ubo, sizeof ubo);
    ++ctx->ring_draws;

    ctx->vk.vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, pipeline);
    VkDescriptorSet sets[2];
    sets[BTF_GPU_SET_MATERIAL] = material->set;
    sets[BTF_GPU_SET_DRAW] = ctx->draw_set;
    uint32_t dynamic_offset = (uint32_t)offset;
    ctx->vk.vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS,
                                    btf_vk__pipeline_layout(ctx, material), 0, 2, sets, 1,
                                    &dynamic_offset);
    ctx->vk.vkCmdBindVertexBuffers(cmd, 0, 1, &info->vertex_buffer, &info->vertex_offset);
    if (info->index_buffer) {
        ctx->vk.vkCmdBindIndexBuffer(cmd, info->index_buffer, info->index_offset, info->index_type);
        ctx->vk.vkCmdDrawIndexed(cmd, info->count, 1, info->first_index, info->vertex_base, 0);
    } else {
        ctx->vk.vkCmdDraw(cmd, info->count, 1, info->first_index, 0);
    }
    return BTF_VK_SUCCESS;
}
