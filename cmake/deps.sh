# Sourced by tests/run and demo/run: the Debian packages btfkit builds and
# tests with, installed when missing (as root), or the exact command printed.
BTF_DEBIAN_PACKAGES="build-essential cmake pkg-config libpng-dev libjpeg62-turbo-dev libopenexr-dev
 libcmocka-dev libcminpack-dev libvulkan-dev mesa-vulkan-drivers vulkan-validationlayers
 glslang-tools spirv-tools gnuplot-nox zlib1g-dev"
# Meshes from files (demo_mesh_import.c: btf-demo --mesh, the viewer).
BTF_DEBIAN_PACKAGES="$BTF_DEBIAN_PACKAGES libassimp-dev"

btf_install_deps() {
    local missing=() p
    for p in $BTF_DEBIAN_PACKAGES; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    if [ "$(id -u)" -eq 0 ]; then
        echo "installing: ${missing[*]}"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq --no-install-recommends "${missing[@]}"
    else
        echo "missing Debian packages; install them with:" >&2
        echo "  sudo apt-get install -y ${missing[*]}" >&2
        return 1
    fi
}

# Pin Vulkan to Mesa lavapipe unless the caller chose a driver.
btf_pin_lavapipe() {
    local icd
    for icd in /usr/share/vulkan/icd.d/lvp_icd.*.json; do
        [ -f "$icd" ] || continue
        : "${VK_DRIVER_FILES:=$icd}"
        : "${VK_ICD_FILENAMES:=$icd}"
        export VK_DRIVER_FILES VK_ICD_FILENAMES
        return 0
    done
}
