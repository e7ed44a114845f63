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

json_field() { # json_field FILE KEY SUBKEY -> number (top-level "KEY":{..."SUBKEY":N})
    python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("%.4f" % d[sys.argv[2]][sys.argv[3]])' "$@"
}
json_base() {
    python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("%.4f" % d["baseline"][sys.argv[2]][sys.argv[3]])' "$@"
}

# bytes per texel of a model's parameters at half precision, per view
bpt() {
    case $1 in laf | laf-poly) echo 30 ;; ptm) echo 36 ;; hsh) echo 54 ;; esac
}

colour() { # colour FILE -> the model's colour score in percent
    python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("%.3f%%" % (100 * d["colour"]["off_colour_share"]))' "$@"
}

rti_table() { # rti_table NAME DATASET HOLDOUT
    local name=$1 data=$2 k=$3
    echo
    echo "**$name** ($($btf info "$data" --json | python3 -c 'import json,sys; d=json.load(sys.stdin); print("%dx%d, %d lights" % (d["width"], d["height"], d["lights"]))'))"
    echo
    echo "| model | MAE all lights | PSNR all lights | colour all lights | MAE held out (every ${k}th light) | PSNR held out | colour held out | bytes/texel |"
    echo "|---|---|---|---|---|---|---|---|"
    local notes=""
    for m in laf laf-poly ptm hsh; do
        local prec=half
        if ! "$btf" fit "$data" -o "$work/$name-$m.exr" --model "$m" --precision half --quiet >/dev/null 2>"$work/$name-$m.err"; then
            # a material beyond the half-float range: stored at float (bytes/texel doubles)
            prec=float
            "$btf" fit "$data" -o "$work/$name-$m.exr" --model "$m" --precision float --quiet --no-resume >/dev/null
            notes="$notes $m"
        fi
        "$btf" eval "$work/$name-$m.exr" "$data" --json --quiet >"$work/$name-$m.json"
        "$btf" eval "$work/$name-$m.exr" "$data" --json --quiet --holdout "$k" >"$work/$name-$m-ho.json"
        local b; b=$(bpt $m); [ $prec = float ] && b="$((b * 2)) (float)"
        echo "| $m | $(json_field "$work/$name-$m.json" mae mean) | $(json_field "$work/$name-$m.json" psnr mean) | $(colour "$work/$name-$m.json") | $(json_field "$work/$name-$m-ho.json" mae mean) | $(json_field "$work/$name-$m-ho.json" psnr mean) | $(colour "$work/$name-$m-ho.json") | $b |"
    done
    [ -z "$notes" ] || { echo; echo "(fitted at float precision, the half-precision fit failing:$notes)"; }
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
