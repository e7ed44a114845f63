/* btf-view's panel: Dear ImGui (Debian's libimgui-dev, with its GLFW and
 * Vulkan backends) drawn in subpass 1 of the viewer's render pass, after the
 * tone map and in the same pass as libbtf_vk's draws. The only C++ of btfkit;
 * the rest of the viewer calls it through view.h. */
extern "C" {
#include "view.h"
}

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include <imgui.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_vulkan.h>

#include <stdio.h>

static void check_vk(VkResult r) {
    if (r < 0)
        fprintf(stderr, "btf-view: ImGui's Vulkan backend: VkResult %d\n", (int)r);
}

/* Uploads the font atlas with a one-time command buffer on the frame pool. */
static int upload_fonts(view_vk *vk) {
    VkCommandBufferAllocateInfo ai = {};
    ai.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO;
    ai.commandPool = vk->pool;
    ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    ai.commandBufferCount = 1;
    VkCommandBuffer cmd = VK_NULL_HANDLE;
    if (vkAllocateCommandBuffers(vk->gpu.device, &ai, &cmd) != VK_SUCCESS)
        return 1;
    VkCommandBufferBeginInfo bi = {};
    bi.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO;
    bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    int rc = 1;
    if (vkBeginCommandBuffer(cmd, &bi) == VK_SUCCESS && ImGui_ImplVulkan_CreateFontsTexture(cmd) &&
        vkEndCommandBuffer(cmd) == VK_SUCCESS) {
        VkSubmitInfo si = {};
        si.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO;
        si.commandBufferCount = 1;
        si.pCommandBuffers = &cmd;
        if (vkQueueSubmit(vk->gpu.queue, 1, &si, VK_NULL_HANDLE) == VK_SUCCESS &&
            vkQueueWaitIdle(vk->gpu.queue) == VK_SUCCESS)
            rc = 0;
    }
    ImGui_ImplVulkan_DestroyFontUploadObjects();
    vkFreeCommandBuffers(vk->gpu.device, vk->pool, 1, &cmd);
    return rc;
}

extern "C" int view_ui_create(GLFWwindow *window, view_vk *vk) {
    IMGUI_CHECKVERSION();
    ImGui::CreateContext();
    ImGuiIO &io = ImGui::GetIO();
    io.IniFilename = NULL; /* no imgui.ini beside the user's files */
    ImGui::StyleColorsDark();
    /* Chains the viewer's own GLFW callbacks, installed before this. */
    if (!ImGui_ImplGlfw_InitForVulkan(window, true))
        return 1;
    ImGui_ImplVulkan_InitInfo ii = {};
    ii.Instance = vk->gpu.instance;
    ii.PhysicalDevice = vk->gpu.physical;
    ii.Device = vk->gpu.device;
    ii.QueueFamily = vk->gpu.family;
    ii.Queue = vk->gpu.queue;
    ii.DescriptorPool = vk->ui_pool;
    ii.Subpass = 1; /* after the tone map, in the scene's render pass */
    ii.MinImageCount = vk->min_images;
    ii.ImageCount = vk->n_images;
    ii.MSAASamples = VK_SAMPLE_COUNT_1_BIT;
    ii.CheckVkResultFn = check_vk;
    if (!ImGui_ImplVulkan_Init(&ii, vk->pass))
        return 1;
    return upload_fonts(vk);
}

extern "C" void view_ui_destroy(void) {
    if (!ImGui::GetCurrentContext())
        return;
    ImGui_ImplVulkan_Shutdown();
    ImGui_ImplGlfw_Shutdown();
    ImGui::DestroyContext();
}

extern "C" void view_ui_set_min_images(uint32_t n) {
    ImGui_ImplVulkan_SetMinImageCount(n);
}

extern "C" int view_ui_wants_mouse(void) {
    return ImGui::GetIO().WantCaptureMouse;
}

extern "C" int view_ui_wants_keyboard(void) {
    return ImGui::GetIO().WantCaptureKeyboard;
}

static void variant_box(view_state *s, const char *label, uint32_t flag) {
    bool on = (s->variant & flag) != 0;
    if (ImGui::Checkbox(label, &on))
        s->variant = on ? (s->variant | flag) : (s->variant & ~flag);
}

extern "C" void view_ui_frame(view_state *s) {
    ImGui_ImplVulkan_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    if (s->panel) {
        /* 300 pixels wide whatever the text (the device name wraps); the
         * height fits the contents (0: auto). */
        ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
        ImGui::SetNextWindowSize(ImVec2(300, 0), ImGuiCond_Always);
        ImGui::Begin("btf-view", NULL, ImGuiWindowFlags_NoResize);
        int mode = (int)s->mode;
        ImGui::TextUnformatted("mode (1-3)");
        ImGui::RadioButton("proposed", &mode, DEMO_MODE_PROPOSED);
        ImGui::SameLine();
        ImGui::RadioButton("lafortune", &mode, DEMO_MODE_LAFORTUNE);
        ImGui::SameLine();
        ImGui::RadioButton("raw", &mode, DEMO_MODE_RAW);
        s->mode = (demo_mode)mode;
        ImGui::Separator();
        variant_box(s, "nearest view (V)", BTF_VK_VARIANT_NEAREST_VIEW);
        variant_box(s, "nearest light (L)", BTF_VK_VARIANT_NEAREST_LIGHT);
        variant_box(s, "exact barycentrics (E)", BTF_VK_VARIANT_EXACT);
        int format = (int)s->format;
        const char *formats[] = {"float32", "float16", "unorm8"};
        if (ImGui::Combo("format (F)", &format, formats, 3) && format != (int)s->format) {
            s->format = (btf_vk_param_format)format;
            s->material_dirty = 1;
        }
        int filter = (int)s->filter;
        const char *filters[] = {"trilinear", "nearest texel"};
        if (ImGui::Combo("filter (T)", &filter, filters, 2) && filter != (int)s->filter) {
            s->filter = (btf_vk_filter)filter;
            s->material_dirty = 1;
        }
        bool point = s->point_light != 0;
        if (ImGui::Checkbox("point light (P)", &point))
            s->point_light = point;
        ImGui::Separator();
        char variant[96];
        view_variant_name(s->variant, s->mode, variant, sizeof variant);
        ImGui::Text("frame %.2f ms (%.0f fps)", s->frame_ms,
                    s->frame_ms > 0.0 ? 1000.0 / s->frame_ms : 0.0);
        ImGui::Text("device memory %.2f MiB", (double)s->device_bytes / (1024.0 * 1024.0));
        ImGui::Text("variant %s", variant);
        ImGui::Text("%ux%u, %s", s->extent.width, s->extent.height, s->present_mode);
        ImGui::TextWrapped("%s", s->device_name);
        ImGui::TextWrapped("%s on %s", s->material_name, s->mesh_name);
        if (s->status[0]) {
            ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.5f, 0.4f, 1.0f));
            ImGui::TextWrapped("%s", s->status);
            ImGui::PopStyleColor();
        }
        ImGui::PushStyleColor(ImGuiCol_Text, ImGui::GetStyle().Colors[ImGuiCol_TextDisabled]);
        ImGui::TextWrapped("left drag orbit, middle pan, wheel zoom, right drag light, H panel, "
                           "R reset, Esc quit");
        ImGui::PopStyleColor();
        ImGui::End();
    }
    ImGui::Render();
}

extern "C" void view_ui_record(VkCommandBuffer cmd) {
    ImGui_ImplVulkan_RenderDrawData(ImGui::GetDrawData(), cmd);
}
