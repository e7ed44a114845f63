#!/usr/bin/env bash
# demo/minimal-engine, the complete engine example of docs/integration.md,
# the way a user builds it: install this build tree into a temporary
# prefix, configure and build the example against it with find_package(btfkit)
# only, make a small material with the installed `btf` (btf synth --material
# lafortune writes one directly, no fitting), run the example offscreen under
# the validation layer (--validate: any message fails it) and check its
# pixels: the sphere in the centre is lit, the corners are the clear colour.
#
# usage: test_minimal_engine.sh BUILD_DIR SOURCE_DIR WORK_DIR [CMAKE] [CC]
# Exit: 0 pass, 1 fail, 77 skip (no Vulkan device or no validation layer:
# install and build still checked).
set -euo pipefail

build=$1 src=$2 work=$3
cmake=${4:-cmake} cc=${5:-cc}
die() { echo "test_minimal_engine: FAIL: $*" >&2; exit 1; }

rm -rf "$work"
mkdir -p "$work"
prefix=$work/prefix

# docs/integration.md walks through the program: each ```c block of its
# numbered sections ("## 1. ...") and the ```cmake block of "## Build and run
# it" is an excerpt of minimal_engine.c (CMakeLists.txt), its lines in the
# file's order, "..." where lines are left out.
awk -v src="$src/demo/minimal-engine" '
    function load(file,   n, line) { n = 0; while ((getline line < file) > 0) { sub(/^ +/, "", line); L[file, ++n] = line } N[file] = n; close(file) }
    BEGIN { c = src "/minimal_engine.c"; k = src "/CMakeLists.txt"; load(c); load(k) }
    /^## / { walk = ($0 ~ /^## [0-9]+\. / || $0 == "## Build and run it") }
    /^```c$/ { f = walk ? c : ""; pos = 0; next }
    /^```cmake$/ { f = walk ? k : ""; pos = 0; next }
    /^```/ { f = ""; next }
    f != "" {
        line = $0; sub(/^ +/, "", line)
        if (line == "..." || line == "") next
        for (p = pos + 1; p <= N[f] && L[f, p] != line; p++) {}
        if (p > N[f]) { printf "docs/integration.md:%d: not in %s (in order): %s\n", NR, f, $0; bad = 1 }
        else pos = p
    }
    END { exit bad }' "$src/docs/integration.md" || die "docs/integration.md quotes lines the example does not have"
"$cmake" --install "$build" --prefix "$prefix" > "$work/install.log" ||
    { cat "$work/install.log" >&2; die "cmake --install"; }
[ -e "$prefix/share/btfkit/meshes/cushion.gltf" ] || die "the cushion mesh is not installed"

"$cmake" -S "$src/demo/minimal-engine" -B "$work/build" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_C_COMPILER="$cc" -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_C_FLAGS=-Werror \
    > "$work/configure.log" 2>&1 || { cat "$work/configure.log" >&2; die "configuring the example"; }
"$cmake" --build "$work/build" > "$work/build.log" 2>&1 ||
    { cat "$work/build.log" >&2; die "building the example"; }
exe=$work/build/minimal-engine
[ -x "$exe" ] || die "no $exe"
echo "built $exe against $prefix"

# Usage errors: exit 2.
rc=0; "$exe" > /dev/null 2>&1 || rc=$?
[ $rc -eq 2 ] || die "no arguments: exit $rc, want 2"

"$prefix/bin/btf" synth --material lafortune --size 16 --out "$work/laf" --quiet ||
    die "btf synth --material lafortune"
material=$work/laf/truth.exr

# A missing material: exit 1 and the file named.
rc=0; "$exe" "$work/none.exr" "$work/x.png" > "$work/missing.log" 2>&1 || rc=$?
if [ $rc -ne 77 ]; then
    [ $rc -eq 1 ] || die "missing material: exit $rc, want 1"
    grep -q "$work/none.exr" "$work/missing.log" || die "missing material: file not named"
fi

rc=0
"$exe" "$material" "$work/frame.png" --frames 5 --validate > "$work/run.log" 2>&1 || rc=$?
cat "$work/run.log"
if [ $rc -eq 77 ]; then
    echo "test_minimal_engine: skip: no Vulkan device or validation layer (built and linked)"
    exit 77
fi
[ $rc -eq 0 ] || die "minimal-engine exited $rc"
grep -q "rendered 5 frames" "$work/run.log" || die "no frame loop"

# The program's own readback: the centre lit, the corner exactly the clear colour.
line=$(grep '^centre pixel: ' "$work/run.log") || die "no pixel line"
echo "$line" | awk '{ gsub(",", ""); c = $3 + $4 + $5; k = $8 + $9 + $10;
    if (!(c > 0.02) || k != 0) exit 1 }' || die "centre not lit or corner not clear: $line"
# The PNG on its own: the pixels that differ from the corner form the
# sphere's square box (tests/png_check.py).
python3 "$src/tests/png_check.py" aspect "$work/frame.png" 1 || die "PNG: not a centred sphere"
rm -rf "$work"
echo "test_minimal_engine: pass"
