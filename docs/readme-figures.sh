#!/usr/bin/env bash
# Reproduces the accuracy tables of the README from a build: fits every model on
# the seven real RTI captures (../shared/data/rti; loewenkopf also in tests/data) and on synthetic wool and stone, scores each on all
# lights and on held-out lights, and prints Markdown tables.
# Usage: docs/readme-figures.sh [BUILD_DIR] [WORK_DIR]   (default build/, /tmp/btf-figures)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
work=${2:-/tmp/btf-figures}
btf=$build/fit/btf
mkdir -p "$work"

# Scores of one model out of a `btf eval --json` report: the material's own
# model ("model") or one of its baselines ("laf", "ptm", "hsh").
# score FILE WHICH -> "MAE | PSNR | colour%"
score() {
    python3 - "$@" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
which = sys.argv[2]
if which == "model":
    s = d
else:
    s = next((b for b in d["baselines"] if b["model"] == which), None)
if s is None or "mae" not in s:
    print("not fitted | | ")
else:
    print("%.4f | %.2f | %.3f%%" % (s["mae"]["mean"], s["psnr"]["mean"],
                                    100 * s["colour"]["off_colour_share"]))
PY
}

# rti_table NAME DATASET HOLDOUT: the default fit (shared lobe shape, mean
# remap) and the paper's reading (per-channel lobes, histogram remap), each
# scored on all lights and on held-out ones; the 1-lobe rows are each
# material's own lobe without its remap, PTM and HSH the baselines btf eval
# fits beside the default material. Bytes per texel: the stored parameters at
# half precision (the remap adds 15 floats per image, shared by all texels).
rti_table() {
    local name=$1 data=$2 k=$3
    echo
    echo "**$name** ($($btf info "$data" --json | python3 -c 'import json,sys; d=json.load(sys.stdin); print("%dx%d, %d lights" % (d["width"], d["height"], d["lights"]))'))"
    echo
    echo "| model | MAE all lights | PSNR all lights | colour all lights | MAE held out (every ${k}th light) | PSNR held out | colour held out | bytes/texel |"
    echo "|---|---|---|---|---|---|---|---|"
    local shape mapping
    for shape in shared per-channel; do
        mapping=mean
        [ $shape = per-channel ] && mapping=histogram
        local out=$work/$name-$shape
        "$btf" fit "$data" -o "$out.exr" --lobe-shape $shape --mapping $mapping --no-resume \
            --quiet >/dev/null
        "$btf" eval "$out.exr" "$data" --json --quiet >"$out.json"
        "$btf" eval "$out.exr" "$data" --json --quiet --holdout "$k" >"$out-ho.json"
    done
    local s=$work/$name-shared p=$work/$name-per-channel
    echo "| laf-poly, shared shape (default) | $(score "$s.json" model) | $(score "$s-ho.json" model) | 14 |"
    echo "| laf 1-lobe, shared shape | $(score "$s.json" laf) | $(score "$s-ho.json" laf) | 14 |"
    echo "| laf-poly, per-channel, histogram | $(score "$p.json" model) | $(score "$p-ho.json" model) | 30 |"
    echo "| laf 1-lobe, per-channel | $(score "$p.json" laf) | $(score "$p-ho.json" laf) | 30 |"
    echo "| ptm | $(score "$s.json" ptm) | $(score "$s-ho.json" ptm) | 36 |"
    echo "| hsh | $(score "$s.json" hsh) | $(score "$s-ho.json" hsh) | 54 |"
}

synth_table() { # synth_table MATERIAL SIZE
    local mat=$1 size=$2 dir=$work/$1-$2
    [ -f "$dir/btfkit-dataset.txt" ] || "$btf" synth --material "$mat" --size "$size" --out "$dir" --quiet
    "$btf" fit "$dir" -o "$dir.exr" --model laf-poly --quiet >/dev/null
    "$btf" eval "$dir.exr" "$dir" --json --quiet >"$dir.json"
    python3 - "$dir.json" "$mat" "$size" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
m, b = d["mae"], d["baseline"]["mae"]
print("| %s %sx%s, 81x81 | %.4f / %.4f / %.4f | %.4f / %.4f / %.4f | %.3f / %.3f / %.3f |" % (
    sys.argv[2], sys.argv[3], sys.argv[3], m["r"], m["g"], m["b"], b["r"], b["g"], b["b"],
    m["r"] / b["r"], m["g"] / b["g"], m["b"] / b["b"]))
EOF
}

echo "### Real RTI captures (half-precision materials)"
for cap in icon-san-michele:6 loewenkopf:6 painted-door:6 fresco-fragment:6 icon-demetrios:6 canvas-fattori:6 canvas-marina:6; do
    name=${cap%%:*}
    k=${cap##*:}
    data=$root/tests/data/rti/$name
    [ -d "$data" ] || data=$root/../shared/data/rti/$name
    [ -d "$data" ] || { echo "($name: not available)"; continue; }
    rti_table "$name" "$data" "$k"
done

echo
echo "### Synthetic BTFs: laf-poly against 1-lobe Lafortune, MAE per channel R / G / B"
echo
echo "| dataset | laf-poly | 1-lobe | ratio |"
echo "|---|---|---|---|"
synth_table wool 64
synth_table stone 64
