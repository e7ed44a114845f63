#!/usr/bin/env bash
# Makes docs/images/viewer.png, the README's screenshot of btf-view: the
# default material (the cached wool) on the default mesh (the cushion),
# camera orbited and the light dragged by the script's steps, the panel
# shown, under Xvfb (xvfb-run) on whatever Vulkan device the loader gives
# (the committed image: lavapipe). A scripted run of the viewer, beside
# docs/readme-figures.sh, which makes the accuracy tables.
# Usage: docs/viewer-screenshot.sh [BUILD_DIR]   (default build/)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
script=$(mktemp)
trap 'rm -f "$script"' EXIT
cat > "$script" <<'STEPS'
0 camera 55 75 3.8
0 pan 150 0
0 light 65 160
4 screenshot docs/images/viewer.png
5 close
STEPS
cd "$root"
xvfb-run -a -s "-screen 0 1280x1024x24" "$build/demo/src/view/btf-view" --validate \
    --size 960x600 --script "$script"
