#!/usr/bin/env bash
# `btf compress`, `btf fit --codebook`, `btf info` and `btf eval` on a
# compressed material, and `btf bench --codebooks`, on a tiny synthetic
# dataset: what they write, what they print, and their refusals (exit 2 naming
# the argument, exit 1 naming the file, nothing written on failure).
#
# usage: test_cli_compress.sh BTF WORK_DIR
# Exit: 0 pass, 1 fail.
set -uo pipefail

btf=$1 work=$2
failures=0
rm -rf "$work"
mkdir -p "$work"
out=$work/stdout err=$work/stderr

run() { # PROGRAM ARGS...: sets rc
    NO_COLOR=1 "$@" > "$out" 2> "$err" < /dev/null
    rc=$?
}
check() { # OK MESSAGE
    if [ "$1" -ne 1 ]; then
        echo "FAIL: $2"
        failures=$((failures + 1))
    fi
}
json() { # EXPR on the JSON in $out
    python3 -c "import json,sys; d = json.load(open('$out')); print($1)"
}

run "$btf" synth --material stone --size 8 --out "$work/stone8" --quiet
check $([ $rc -eq 0 ] && echo 1 || echo 0) "btf synth: exit $rc"
run "$btf" fit "$work/stone8" -o "$work/m.exr" --threads 2 --quiet
check $([ $rc -eq 0 ] && echo 1 || echo 0) "btf fit: exit $rc $(head -c 200 "$err")"

# a codebook of 8 entries, against the dataset
run "$btf" compress "$work/m.exr" -o "$work/z8.exr" --codebook 8 --dataset "$work/stone8" \
    --threads 2 --json
check $([ $rc -eq 0 ] && [ ! -s "$err" ] && [ -s "$work/z8.exr" ] && echo 1 || echo 0) \
    "btf compress --codebook 8: exit $rc, stderr '$(head -c 200 "$err")'"
if [ $rc -eq 0 ]; then
    check $(json 'int(d["codebook"] <= 8 and d["index_bits"] == 8 and d["mae"] > 0 and d["mae"] - d["mae_uncompressed"] < 0.05)') \
        "btf compress --json: $(head -c 300 "$out")"
fi
# the same bytes for another thread count
run "$btf" compress "$work/m.exr" -o "$work/z8b.exr" --codebook 8 --dataset "$work/stone8" \
    --threads 1 --quiet
check $([ $rc -eq 0 ] && [ ! -s "$out" ] && [ ! -s "$err" ] && cmp -s "$work/z8.exr" "$work/z8b.exr" &&
    echo 1 || echo 0) "btf compress --threads 1 --quiet: exit $rc, prints nothing, same file as --threads 2"

# btf info shows the codebook
run "$btf" info "$work/z8.exr"
check $([ $rc -eq 0 ] && grep -q '^codebook .* entries a view, 8-bit indices, 1 view an index map' "$out" &&
    grep -q 'format version 4' "$out" && grep -q 'the last lobe the diffuse term' "$out" &&
    echo 1 || echo 0) "btf info on a compressed material (the default's diffuse term: version 4): $(head -c 400 "$out")"
run "$btf" info "$work/z8.exr" --json
check $([ $rc -eq 0 ] && [ "$(json 'd["index_bits"]')" = 8 ] && echo 1 || echo 0) \
    "btf info --json: $(head -c 300 "$out")"

# btf eval scores it, close to the compressor's own measure
run "$btf" compress "$work/m.exr" -o "$work/z8.exr" --codebook 8 --dataset "$work/stone8" --json
zmae=$(json 'd["mae"]')
# the colour scores (issue 13's): the lit samples are the images' own, the off-colour share close
zlit=$(json 'd["colour"]["lit"]')
zoff=$(json 'd["colour"]["off_share"]')
check $(json 'int(d["colour"]["lit"] > 0 and d["colour_uncompressed"]["lit"] == d["colour"]["lit"])') \
    "btf compress --json colour scores: $(tail -c 400 "$out")"
run "$btf" eval "$work/z8.exr" "$work/stone8" --json --quiet
check $([ $rc -eq 0 ] && python3 -c "import json; d = json.load(open('$out')); assert abs(d['mae']['mean'] - $zmae) < 2e-3" &&
    echo 1 || echo 0) "btf eval of the compressed material: exit $rc, MAE vs the compressor's $zmae"
check $(python3 -c "import json; c = json.load(open('$out'))['colour']; print(int(c['lit_samples'] == $zlit and abs(c['off_colour_share'] - $zoff) < 0.01))") \
    "btf eval's colour score of the compressed material vs the compressor's (lit $zlit, off $zoff)"

# shared index maps, an error budget
run "$btf" compress "$work/m.exr" -o "$work/ziv.exr" --codebook 4 --index-views 81 --quiet
check $([ $rc -eq 0 ] && echo 1 || echo 0) "btf compress --index-views 81: exit $rc $(head -c 200 "$err")"
run "$btf" info "$work/ziv.exr" --json
check $([ "$(json 'd["index_maps"]')" = 1 ] && echo 1 || echo 0) "--index-views 81: one index map"
run "$btf" compress "$work/m.exr" -o "$work/zb.exr" --max-mae 0.01 --json
check $([ $rc -eq 0 ] && python3 -c "import json; d = json.load(open('$out')); assert d['mae'] <= 0.01 and d['trials'] >= 1" &&
    echo 1 || echo 0) "btf compress --max-mae 0.01: $(head -c 300 "$out")"

# btf fit --codebook
run "$btf" fit "$work/stone8" -o "$work/fz.exr" --codebook 16 --threads 2 --quiet
check $([ $rc -eq 0 ] && [ ! -s "$out" ] && echo 1 || echo 0) "btf fit --codebook 16 --quiet: exit $rc, prints '$(head -c 200 "$out" "$err")'"
run "$btf" info "$work/fz.exr" --json
check $([ $rc -eq 0 ] && python3 -c "import json; d = json.load(open('$out')); assert 1 <= d['codebook_size'] <= 16" &&
    echo 1 || echo 0) "btf fit --codebook 16 wrote a compressed material: $(head -c 300 "$out")"

# refusals: usage errors name the argument and write nothing
for args in "--codebook 0" "--codebook 70000" "--max-mae -1" "" "--codebook 4 --max-mae 0.1" \
    "--codebook 4 --index-views 82"; do
    rm -f "$work/bad.exr"
    # shellcheck disable=SC2086
    run "$btf" compress "$work/m.exr" -o "$work/bad.exr" $args
    check $([ $rc -eq 2 ] && [ -s "$err" ] && [ ! -e "$work/bad.exr" ] && echo 1 || echo 0) \
        "btf compress $args: exit $rc (want 2), stderr '$(head -c 160 "$err")', no output"
done
run "$btf" compress "$work/m.exr" -o "$work/bad.exr" --codebook 70000
check $(grep -q -- '--codebook' "$err" && echo 1 || echo 0) "--codebook 70000: the message names the option"
run "$btf" compress "$work/missing.exr" -o "$work/bad.exr" --codebook 4
check $([ $rc -eq 1 ] && grep -q 'missing.exr' "$err" && [ ! -e "$work/bad.exr" ] && echo 1 || echo 0) \
    "btf compress of a missing file: exit $rc, '$(head -c 160 "$err")'"
run "$btf" compress "$work/z8.exr" -o "$work/bad.exr" --codebook 4
check $([ $rc -eq 2 ] && grep -q 'compressed already' "$err" && echo 1 || echo 0) \
    "btf compress of a compressed material: exit $rc, '$(head -c 160 "$err")'"
run "$btf" compress "$work/m.exr" -o "$work/m.exr" --codebook 4
check $([ $rc -eq 2 ] && grep -q 'overwrite' "$err" && echo 1 || echo 0) \
    "btf compress -o INPUT: exit $rc, '$(head -c 160 "$err")'"
run "$btf" fit "$work/stone8" -o "$work/shard.exr" --views 0-3 --codebook 8 --quiet
check $([ $rc -eq 2 ] && grep -q 'shard' "$err" && echo 1 || echo 0) \
    "btf fit --views --codebook: exit $rc, '$(head -c 160 "$err")'"

# the sweep
run "$btf" bench "$work/stone8" --material "$work/m.exr" --codebooks 2,8 --threads 2 --json
check $([ $rc -eq 0 ] && python3 -c "
import json; d = json.load(open('$out')); r = d['rows']
assert [x['codebook'] for x in r] == [2, 8], r
assert all(x['bytes_on_disk'] > 0 and x['device_bytes'] > 0 and x['ratio_raw'] > 1 for x in r)
assert r[1]['mae'] <= r[0]['mae'] + 1e-6, r
assert d['uncompressed']['mae'] > 0" && echo 1 || echo 0) "btf bench --codebooks 2,8: exit $rc, $(head -c 400 "$out" "$err")"
if command -v gnuplot > /dev/null; then
    run "$btf" bench "$work/stone8" --material "$work/m.exr" --codebooks 4 --plot "$work/z.png" --quiet
    check $([ $rc -eq 0 ] && [ -s "$work/z.png" ] && echo 1 || echo 0) "btf bench --codebooks --plot: exit $rc $(head -c 200 "$err")"
fi
run "$btf" bench "$work/stone8" --material "$work/m.exr" --codebooks 4,x
check $([ $rc -eq 2 ] && grep -q -- '--codebooks' "$err" && echo 1 || echo 0) "--codebooks 4,x: exit $rc"

echo "btf compress: $failures failures"
[ $failures -eq 0 ]
