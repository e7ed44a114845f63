#!/usr/bin/env bash
# The integration contract exercised the way an engine meets it: install this
# build tree into a temporary prefix, check what landed there, then build the
# separate project tests/consumer/ against that prefix with CMake
# (find_package(btfkit), shared and static) and with pkg-config (shared and
# static), and run each binary: it writes and loads a material with
# libbtf_fit, renders it with libbtf_vk on its own Vulkan device and checks
# the pixels.
#
# usage: test_consumer.sh BUILD_DIR SOURCE_DIR WORK_DIR [CMAKE] [CC] [PKG_CONFIG]
# Exit: 0 pass, 1 fail, 77 skip (no Vulkan device: everything else still checked).
set -euo pipefail

build=$1 src=$2 work=$3
cmake=${4:-cmake} cc=${5:-cc} pkgconfig=${6:-pkg-config}
t0=$EPOCHREALTIME
step() { awk -v a="$t0" -v b="$EPOCHREALTIME" -v m="$*" 'BEGIN { printf "[%5.1fs] %s\n", b - a, m }'; }
die() { echo "test_consumer: FAIL: $*" >&2; exit 1; }

rm -rf "$work"
mkdir -p "$work"
prefix=$work/prefix

step "cmake --install $build --prefix $prefix"
"$cmake" --install "$build" --prefix "$prefix" > "$work/install.log" || {
    cat "$work/install.log" >&2; die "cmake --install failed"; }

# ---- the installed tree ----
pcdir=$(find "$prefix" -path '*/pkgconfig/btfkit-vk.pc' -printf '%h\n' | head -1)
[ -n "$pcdir" ] || die "no btfkit-vk.pc under $prefix"
libdir=$(dirname "$pcdir")
for f in include/btf_vk.h include/btf/btf_common.h include/btf/btf_material.h \
         bin/btf bin/btf-demo \
         share/btfkit/shaders/btf_vertex.vert.spv share/btfkit/shaders/btf_material.frag.spv \
         share/doc/btfkit/integration.md; do
    [ -e "$prefix/$f" ] || die "not installed: $f"
done
for h in "$src"/fit/include/btf/*.h; do
    [ -e "$prefix/include/btf/$(basename "$h")" ] || die "header not installed: $h"
done
[ -e "$libdir/cmake/btfkit/btfkitConfig.cmake" ] || die "no btfkitConfig.cmake in $libdir/cmake/btfkit"
for a in libbtf_fit.a libbtf_vk.a; do
    [ -e "$libdir/$a" ] || die "not installed: $libdir/$a"
done
shared=0
if [ -e "$libdir/libbtf_fit.so" ]; then
    shared=1
    for l in btf_fit btf_vk; do
        so=$(readlink -f "$libdir/lib$l.so")
        soname=$(readelf -d "$so" | sed -n 's/.*(SONAME).*\[\(.*\)\]/\1/p')
        [ -n "$soname" ] && [ -e "$libdir/$soname" ] || die "lib$l.so: no SONAME link ($soname)"
        case $(basename "$so") in "$soname".*) ;; *) die "$so: file name does not extend SONAME $soname";; esac
        # Only the public API is exported: no btf__ internals, no embedded SPIR-V arrays.
        exports=$(nm -D --defined-only "$so" | awk '$2 ~ /[TDRB]/ {print $3}')
        if echo "$exports" | grep -qv '^btf_[a-z]'; then
            die "lib$l.so exports non-API symbols: $(echo "$exports" | grep -v '^btf_[a-z]' | head -3 | tr '\n' ' ')"
        fi
        echo "  $(basename "$so"): SONAME $soname, $(echo "$exports" | wc -l) exported symbols"
    done
    nm -D --defined-only "$libdir/libbtf_vk.so" | grep -q ' btf_vk_context_create$' ||
        die "libbtf_vk.so does not export btf_vk_context_create"
fi
# The installed programs are statically linked against btfkit and run anywhere.
for p in btf btf-demo; do
    if readelf -d "$prefix/bin/$p" | grep -q 'NEEDED.*libbtf'; then die "bin/$p needs a libbtf shared library"; fi
done
"$prefix/bin/btf" --version | grep -q "btfkit" || die "installed btf --version"
"$prefix/bin/btf-demo" --help > /dev/null || die "installed btf-demo --help"
step "installed tree checked (shared libraries: $shared)"

run_consumer() { # NAME BINARY [env...]
    local name=$1 bin=$2 rc=0
    shift 2
    mkdir -p "$work/run-$name"
    env "$@" "$bin" "$work/run-$name" > "$work/run-$name.log" 2>&1 || rc=$?
    sed "s/^/  $name: /" "$work/run-$name.log"
    if [ $rc -eq 77 ]; then
        skipped=1
    elif [ $rc -ne 0 ]; then
        die "$name exited $rc"
    fi
}
skipped=0

# ---- CMake: find_package(btfkit) ----
"$cmake" -S "$src/tests/consumer" -B "$work/cmake" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_C_COMPILER="$cc" -DCMAKE_PREFIX_PATH="$prefix" > "$work/cmake-configure.log" 2>&1 || {
    cat "$work/cmake-configure.log" >&2; die "configuring tests/consumer with CMake"; }
"$cmake" --build "$work/cmake" -j2 > "$work/cmake-build.log" 2>&1 || {
    cat "$work/cmake-build.log" >&2; die "building tests/consumer with CMake"; }
step "CMake consumer built"
# The package's own paths are right wherever it is installed (the config
# files of its dependencies must not move them), and finding those
# dependencies prints nothing of theirs.
shader_dir=$(sed -n 's/^-- btfkit [0-9.]*: shaders in //p' "$work/cmake-configure.log")
[ "$shader_dir" = "$prefix/share/btfkit/shaders" ] ||
    die "btfkit_SHADER_DIR is '$shader_dir', want $prefix/share/btfkit/shaders"
[ -e "$shader_dir/btf_material.frag.spv" ] || die "btfkit_SHADER_DIR $shader_dir holds no shaders"
if grep -E 'does not exist|PyImath|Imath' "$work/cmake-configure.log"; then
    die "configuring against the package printed the lines above"
fi
[ -x "$work/cmake/consumer_static" ] || die "btfkit::vk_static was not provided by the package"
if [ $shared -eq 1 ]; then
    readelf -d "$work/cmake/consumer" | grep -q 'NEEDED.*libbtf_vk\.so' ||
        die "CMake consumer is not linked to libbtf_vk.so"
fi
if readelf -d "$work/cmake/consumer_static" | grep -q 'NEEDED.*libbtf'; then
    die "CMake consumer_static needs a libbtf shared library"
fi
run_consumer cmake-shared "$work/cmake/consumer"
run_consumer cmake-static "$work/cmake/consumer_static"
step "CMake consumers ran"

# ---- pkg-config ----
mkdir -p "$work/pc"
targets="$work/pc/consumer-pc-static"
[ $shared -eq 1 ] && targets="$work/pc/consumer-pc $targets"
PKG_CONFIG_PATH="$pcdir" make -s -f "$src/tests/consumer/Makefile" O="$work/pc" CC="$cc" \
    PKG_CONFIG="$pkgconfig" $targets > "$work/pc-build.log" 2>&1 || {
    cat "$work/pc-build.log" >&2; die "building tests/consumer with pkg-config"; }
step "pkg-config consumer built"
if [ $shared -eq 1 ]; then
    run_consumer pc-shared "$work/pc/consumer-pc" LD_LIBRARY_PATH="$libdir"
fi
run_consumer pc-static "$work/pc/consumer-pc-static"
step "pkg-config consumers ran"

if [ $skipped -eq 1 ]; then
    echo "test_consumer: skip: no Vulkan device (install, builds and links checked)"
    exit 77
fi
rm -rf "$work"
echo "test_consumer: pass"
