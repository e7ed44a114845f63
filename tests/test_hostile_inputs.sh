#!/usr/bin/env bash
# Quirky but real-world inputs of issue 14 that once crashed, hung, wrote
# over an input or were silently accepted: each must now get the exit code
# and the message docs/robustness.md lists.
#
# usage: test_hostile_inputs.sh BTF SOURCE_DIR WORK_DIR [BTF_DEMO]
# Exit: 0 pass, 1 fail.
set -uo pipefail

btf=$1 src=$2 work=$3 demo=${4:-}
failures=0
rm -rf "$work"
mkdir -p "$work"
out=$work/stdout err=$work/stderr

run() { # ARGS...: sets rc
    NO_COLOR=1 timeout 60 "$btf" "$@" > "$out" 2> "$err" < /dev/null
    rc=$?
}

fail() {
    echo "FAIL: $*"
    echo "  stderr: $(head -c 600 "$err")"
    failures=$((failures + 1))
}

# expect NAME RC STDERR-SUBSTRING ARGS...
expect() {
    local name=$1 want=$2 msg=$3
    shift 3
    run "$@"
    if [ "$rc" -ne "$want" ]; then
        fail "$name: exit $rc, want $want"
    elif [ -n "$msg" ] && ! grep -qF -- "$msg" "$err"; then
        fail "$name: stderr lacks '$msg'"
    fi
}

# A small RTI capture: 12 of Loewenkopf's lights.
lw=$src/tests/data/rti/loewenkopf
ds=$work/rti12
mkdir -p "$ds/jpg"
echo 12 > "$ds/dirs.lp"
grep -v '^[0-9]*$' "$lw/dirs.lp" | head -12 | while read -r f x y z; do
    cp "$lw/$f" "$ds/$f"
    echo "$f $x $y $z" >> "$ds/dirs.lp"
done

# item 3: an empty --views list is a usage error
expect views-empty 2 "--views" fit "$ds" -o "$work/m.exr" --views ''
expect views-empty-eq 2 "--views" fit "$ds" -o "$work/m.exr" --views=

# item 4: an output that is an input (by inode, also through a link)
cp "$ds/dirs.lp" "$work/dirs.lp.orig"
expect out-is-lp 1 "is a file of the dataset" fit "$ds" -o "$ds/dirs.lp"
cmp -s "$ds/dirs.lp" "$work/dirs.lp.orig" || fail "out-is-lp: dirs.lp was changed"
first=$(sed -n 2p "$ds/dirs.lp" | cut -d' ' -f1)
cp "$ds/$first" "$work/img.orig"
expect out-is-image 1 "is an image of the dataset" fit "$ds" -o "$ds/$first"
cmp -s "$ds/$first" "$work/img.orig" || fail "out-is-image: the image was changed"
ln -s "$ds/dirs.lp" "$work/link.exr"
expect out-is-lp-link 1 "is a file of the dataset" fit "$ds" -o "$work/link.exr"
cmp -s "$ds/dirs.lp" "$work/dirs.lp.orig" || fail "out-is-lp-link: dirs.lp was changed"

# item 5: '' and a folder are refused before fitting, leaving no .ckpt
(cd "$work" && NO_COLOR=1 timeout 60 "$btf" fit "$ds" -o '' > "$out" 2> "$err")
rc=$?
[ "$rc" -eq 1 ] && grep -qF "output path is empty" "$err" || fail "out-empty: exit $rc"
[ -e "$work/.ckpt" ] && fail "out-empty: left $work/.ckpt"
grep -qF "view " "$err" && fail "out-empty: fitted views before failing"
mkdir -p "$work/adir"
expect out-dir 1 "the output is a folder" fit "$ds" -o "$work/adir"
[ -e "$work/adir.ckpt" ] && fail "out-dir: left adir.ckpt"

# item 13: a fit failing before any view was fitted leaves no empty .ckpt
bad=$work/badimg
cp -r "$ds" "$bad"
head -c 100 "$lw/$first" > "$bad/$first"
expect fail-early 1 "" fit "$bad" -o "$work/early.exr"
[ -e "$work/early.exr.ckpt" ] && fail "fail-early: left early.exr.ckpt/"

# item 14: a FIFO named like an image is refused, not waited on
# (in an .lp capture it counts as a missing image; in a folder of UBO2003
# names, found by listing the folder, the fit refuses it by name)
fifo=$work/fifo
cp -r "$ds" "$fifo"
rm "$fifo/$first"
mkfifo "$fifo/$first"
expect fifo-rti 1 "is missing" fit "$fifo" -o "$work/fifo.exr"
ubo=$work/ubo-fifo
mkdir -p "$ubo"
cp "$ds/$first" "$ubo/tl015_pl000_tv000_pv000.jpg"
cp "$ds/$first" "$ubo/tl030_pl000_tv000_pv000.jpg"
mkfifo "$ubo/tl045_pl000_tv000_pv000.jpg"
expect fifo-ubo 1 "tl045_pl000_tv000_pv000.jpg: not a regular file (a FIFO)" fit "$ubo" -o "$work/fifo.exr"

# item 15: an empty folder is an error, not undefined behaviour (qsort of NULL)
mkdir -p "$work/empty"
expect empty-dir 1 "$work/empty" info "$work/empty"

# item 7: a material is scored only against the dataset it was fitted from
expect fit-rti12 0 "" fit "$ds" -o "$work/rti12.exr" --threads 1 -q
expect eval-same 0 "" eval "$work/rti12.exr" "$ds" --threads 1 -q
rot=$work/rti12-rot # the same images, the lights rotated by 90 degrees
mkdir -p "$rot"
cp -r "$ds/jpg" "$rot/"
awk 'NF == 4 { print $1, -$3, $2, $4; next } { print }' "$ds/dirs.lp" > "$rot/dirs.lp"
expect eval-rotated 1 "is not light 0 of" eval "$work/rti12.exr" "$rot" -q
other=$work/rti12-other # the same names and lights, other images
cp -r "$ds" "$other"
i=0
for f in $(grep -v '^[0-9]*$' "$ds/dirs.lp" | cut -d' ' -f1); do
    i=$((i + 1))
    cp "$lw/$(grep -v '^[0-9]*$' "$lw/dirs.lp" | sed -n "$((i + 100))p" | cut -d' ' -f1)" "$other/$f"
done
expect eval-other 1 "image files (names, sizes) differ" eval "$work/rti12.exr" "$other" -q
expect eval-other-forced 0 "" eval "$work/rti12.exr" "$other" -q --any-dataset --threads 1

# item 9: --images DIR is created when missing, refused when it cannot be
expect images-created 0 "" eval "$work/rti12.exr" "$ds" -q --threads 1 --images "$work/strips"
ls "$work/strips"/view000_light*.png > /dev/null 2>&1 || fail "images-created: no strips"
expect images-no-parent 1 "cannot create the folder" eval "$work/rti12.exr" "$ds" -q \
    --images "$work/nowhere/strips"
expect images-a-file 1 "not a folder" eval "$work/rti12.exr" "$ds" -q --images "$ds/dirs.lp"

# item 10: --json is valid JSON for paths with quotes, backslashes and tabs
# (btf fit printed them raw; one writer, btf_cli_json_string, for all)
if command -v python3 > /dev/null; then
    odd=$work/'q"uo\te	d'
    mkdir -p "$odd"
    json_ok() { # NAME
        if [ "$rc" -ne 0 ]; then
            fail "json $1: exit $rc"
        elif ! python3 -c 'import json, sys; json.load(open(sys.argv[1]))' "$out" 2> /dev/null; then
            fail "json $1: not valid JSON: $(head -c 300 "$out")"
        fi
    }
    run fit "$ds" -o "$odd/m.exr" --threads 1 --json
    json_ok fit
    run info "$odd/m.exr" --json
    json_ok info-material
    run eval "$odd/m.exr" "$ds" --threads 1 --json
    json_ok eval
    cp -r "$ds" "$odd/ds"
    run info "$odd/ds" --json
    json_ok info-dataset
else
    echo "skipped json: no python3 to validate it"
fi

# item 12: .lp lights below the horizon, an image listed twice with other
# vectors, an image no line names: warnings (btf info exits 1 on warnings);
# btf fit refuses lights below the horizon unless asked
lpw=$work/lp-warn
cp -r "$ds" "$lpw"
cp "$lw/jpg/Loewenkopf_klein_0100.jpg" "$lpw/jpg/"
awk 'NR == 3 { print $1, $2, $3, -$4; next } { print }' "$ds/dirs.lp" > "$lpw/dirs.lp"
sed -n 4p "$ds/dirs.lp" | awk '{ print $1, $2 + 0.1, $3, $4 }' >> "$lpw/dirs.lp"
run info "$lpw"
grep -qF "1 of the 13 lights is below the horizon" "$out" || fail "lp-below: no warning"
grep -qF "is listed twice with different light vectors" "$out" || fail "lp-twice: no warning"
grep -qF "1 image beside the listed ones is not listed (first: Loewenkopf_klein_0100.jpg)" "$out" \
    || fail "lp-unlisted: no warning"
expect lp-below-fit 1 "below the horizon; fix the light directions" fit "$lpw" -o "$work/lpw.exr"

# item 6: a header claiming more pixels than its file can hold is refused by
# btf info and btf fit at once (a 69-byte PNG claiming 16384x16384 took 65 s
# and 15.7 GB); a fit needing more memory than the process may have is
# refused before allocating (checked under a 2 GB address-space limit where
# the build runs under one, i.e. not under ASan)
hostile=$src/tests/data/hostile
expect huge-header-info 1 "claims 16384x16384 pixels, more than the file's 69 bytes" info "$hostile/huge-header"
expect huge-header-fit 1 "claims 16384x16384 pixels" fit "$hostile/huge-header" -o "$work/huge.exr"
expect huge-60000-info 1 "images of 60000 x 60000 pixels exceed the limit" info "$hostile/huge-60000"
expect big-images-info 0 "" info "$hostile/big-images"
if (ulimit -v 2000000 && "$btf" --version > /dev/null 2>&1); then
    (ulimit -v 2000000 && NO_COLOR=1 timeout 60 "$btf" fit "$hostile/big-images" -o "$work/big.exr" \
        > "$out" 2> "$err")
    rc=$?
    [ "$rc" -eq 1 ] && grep -qF "GiB of memory" "$err" || fail "big-images-fit: exit $rc"
    [ -e "$work/big.exr.ckpt" ] && fail "big-images-fit: left big.exr.ckpt/"
else
    echo "skipped big-images-fit: the build does not run under ulimit -v"
fi

# item 16: btf-demo names a shard as such (checked before any GPU is needed)
if [ -n "$demo" ]; then
    expect synth8 0 "" synth --material stone --size 8 --out "$work/s8" -q
    expect shard 0 "" fit "$work/s8" --views 0-1 -o "$work/s01.exr" --threads 1 -q
    NO_COLOR=1 timeout 60 "$demo" --material "$work/s01.exr" --out "$work/s01.png" > "$out" 2> "$err"
    rc=$?
    [ "$rc" -eq 1 ] && grep -qF "s01.exr is a shard: it holds 2 of the material's 81 views" "$err" \
        || fail "demo-shard: exit $rc"
fi

if [ "$failures" -ne 0 ]; then
    echo "$failures failure(s)"
    exit 1
fi
echo "all hostile inputs handled"
