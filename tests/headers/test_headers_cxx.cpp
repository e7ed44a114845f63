// Every public header from C++, calling into the C libraries: a missing
// extern "C" would mangle the names and fail the link, a C-only construct
// (designated initialisers, _Static_assert, implicit void* conversions in an
// inline function) would fail the compile.
#include <btf/btf_common.h>
#include <btf/btf_compress.h>
#include <btf/btf_dataset.h>
#include <btf/btf_gpu_layout.h>
#include <btf/btf_image.h>
#include <btf/btf_interp.h>
#include <btf/btf_limits.h>
#include <btf/btf_material.h>
#include <btf/btf_model.h>
#include <btf/btf_reference.h>
#include <btf/btf_sampling.h>
#include <btf/btf_synth.h>
#ifdef BTF_HEADERS_WITH_VK
#include <btf_vk.h>
#endif

#include <cmath>
#include <cstdio>
#include <cstring>

static int failures = 0;

static void check(bool ok, const char *what) {
    if (!ok) {
        std::fprintf(stderr, "test_headers_cxx: FAIL: %s\n", what);
        failures++;
    }
}

int main() {
    check(std::strcmp(btf_strerror(BTF_OK), btf_strerror(BTF_ERROR_IO)) != 0,
          "btf_strerror distinguishes results");
    check(btf_model_param_count(BTF_MODEL_LAFORTUNE, 2) == 10, "5 parameters a lobe");

    btf_error err = {};
    btf_sampling s = {};
    check(btf_sampling_create(BTF_SAMPLING_UBO2003, nullptr, &s, &err) == BTF_OK && s.count == 81,
          "UBO2003 has 81 directions");
    if (s.dirs)
        btf_sampling_free(&s);
    const float lobe[5] = {0.5f, 0.0f, 0.0f, 1.0f, 2.0f}; // rho, d, n
    check(std::fabs(btf_lafortune_eval(lobe, 1, 0.0f, 0.6f, 0.8f) - 0.32f) < 1e-6f,
          "btf_lafortune_eval: 0.5 * 0.8^2");
    btf_direction d = btf_direction_from_angles(60.0f, 90.0f);
    check(std::fabs(d.z - 0.5f) < 1e-6f && std::fabs(d.y - 0.8660254f) < 1e-6f,
          "btf_direction_from_angles(60, 90)");
    btf_material_create_info ci = {};
    ci.model = BTF_MODEL_LAFORTUNE_POLY;
    check(ci.lobes == 0 && ci.views == nullptr, "create info zero-initialises in C++");

#ifdef BTF_HEADERS_WITH_VK
    check(std::strcmp(btf_vk_param_format_name(BTF_VK_PARAM_FLOAT16), "float16") == 0,
          "btf_vk_param_format_name");
    check(btf_vk_strerror(BTF_VK_ERROR_LIMIT) != nullptr, "btf_vk_strerror");
    size_t bytes = 0;
    const uint32_t *code = btf_vk_shader_code(BTF_VK_SHADER_FRAGMENT, &bytes);
    check(code && bytes >= 20 && bytes % 4 == 0 && code[0] == 0x07230203u,
          "embedded fragment shader is SPIR-V");
    static_assert(sizeof(btf_vk_vertex) == 48, "btf_vk_vertex is 48 bytes");
    btf_vk_init_info ii = {};
    check(ii.render_pass == VK_NULL_HANDLE && ii.frames_in_flight == 0, "init info zeroes");
    uint32_t variant = BTF_VK_VARIANT_NO_REMAP | BTF_VK_VARIANT_EXACT;
    check(variant == 9u, "variant flags combine");
#endif
    if (failures == 0)
        std::printf("test_headers_cxx: every public header compiled and linked from C++\n");
    return failures ? 1 : 0;
}
