#!/usr/bin/env bash
# The command-line conventions every btfkit program follows, checked for
# `btf`, each of its subcommands (taken from `btf --help`, so a new one is
# checked without editing this file) and `btf-demo`:
#   --help         exit 0, usage on stdout, nothing on stderr, an example
#   --version      exit 0, the version on stdout
#   unknown option exit 2, nothing on stdout, stderr names the option
#   --quiet and (where a report is printed) --json documented in --help
# plus: `btf` alone and an unknown command are usage errors, and a run with
# stderr not a terminal draws no progress bar.
#
# usage: test_cli_conventions.sh BTF VERSION WORK_DIR [BTF_DEMO]
# Exit: 0 pass, 1 fail.
set -uo pipefail

btf=$1 version=$2 work=$3 demo=${4:-}
# Gaps in files other engineers own, reported rather than fixed here: each
# is printed as a known gap while it lasts and as fixed once it is.
KNOWN_GAPS=" "

failures=0 gaps=0
rm -rf "$work"
mkdir -p "$work"
out=$work/stdout err=$work/stderr

result() { # KEY OK MESSAGE
    local key=$1 ok=$2 msg=$3
    if [[ $KNOWN_GAPS == *" $key "* ]]; then
        if [ "$ok" -eq 1 ]; then
            echo "fixed (remove '$key' from KNOWN_GAPS): $msg"
        else
            echo "known gap: $msg"
            gaps=$((gaps + 1))
        fi
    elif [ "$ok" -ne 1 ]; then
        echo "FAIL: $msg"
        failures=$((failures + 1))
    fi
}

run() { # PROGRAM ARGS...: sets rc
    NO_COLOR=1 "$@" > "$out" 2> "$err" < /dev/null
    rc=$?
}

check_program() { # KEY DISPLAY-NAME COMMAND... (the program, or btf + subcommand)
    local key=$1 name=$2
    shift 2
    run "$@" --help
    result "$key:help" $([ $rc -eq 0 ] && echo 1 || echo 0) "$name --help exits $rc (want 0)"
    result "$key:help" $([ -s "$out" ] && [ ! -s "$err" ] && echo 1 || echo 0) \
        "$name --help: usage on stdout, nothing on stderr"
    result "$key:example" $(grep -qi 'example' "$out" && echo 1 || echo 0) \
        "$name --help shows no example"
    local help
    help=$(cat "$out")
    result "$key:--quiet" $(grep -q -- '--quiet' <<< "$help" && echo 1 || echo 0) \
        "$name --help documents no --quiet"
    if [ "${report[$key]:-0}" -eq 1 ]; then
        result "$key:--json" $(grep -q -- '--json' <<< "$help" && echo 1 || echo 0) \
            "$name prints a report but --help documents no --json"
    fi

    run "$@" --version
    result "$key:--version" $([ $rc -eq 0 ] && grep -q "$version" "$out" && echo 1 || echo 0) \
        "$name --version exits $rc, prints '$(head -c 80 "$out")' (want 0 and $version)"

    run "$@" --no-such-option
    result "$key:unknown" $([ $rc -eq 2 ] && echo 1 || echo 0) \
        "$name --no-such-option exits $rc (want 2)"
    result "$key:unknown" $(grep -q -- '--no-such-option' "$err" && [ ! -s "$out" ] && echo 1 || echo 0) \
        "$name --no-such-option: stderr must name the option, stdout stay empty"
}

# Which programs print a report (and so owe a --json).
declare -A report=([btf]=0 [info]=1 [fit]=1 [eval]=1 [synth]=1 [bench]=1 [merge]=1 [compress]=1
                   [btf-demo]=1)

# ---- btf itself ----
run "$btf"
result btf:noargs $([ $rc -eq 2 ] && [ -s "$err" ] && [ ! -s "$out" ] && echo 1 || echo 0) \
    "btf without a command exits $rc (want 2, usage on stderr)"
run "$btf" no-such-command
result btf:unknown-command $([ $rc -eq 2 ] && grep -q 'no-such-command' "$err" && echo 1 || echo 0) \
    "btf no-such-command exits $rc (want 2, stderr naming it)"
run "$btf" --help
result btf:help $([ $rc -eq 0 ] && grep -qi example "$out" && echo 1 || echo 0) "btf --help (exit 0, an example)"
run "$btf" --version
result btf:--version $([ $rc -eq 0 ] && grep -q "$version" "$out" && echo 1 || echo 0) "btf --version"
run "$btf" --no-such-option
result btf:unknown $([ $rc -eq 2 ] && grep -q -- '--no-such-option' "$err" && echo 1 || echo 0) \
    "btf --no-such-option exits $rc (want 2, stderr naming it)"

run "$btf" --help
commands=$(awk '/^commands:/ {on = 1; next} on && /^  [a-z]/ {print $1} on && /^$/ {exit}' "$out")
[ -n "$commands" ] || result btf:commands 0 "btf --help lists no commands"
for c in $commands; do
    check_program "$c" "btf $c" "$btf" "$c"
done

# ---- btf-demo ----
if [ -n "$demo" ]; then
    check_program btf-demo btf-demo "$demo"
fi

# ---- btf-demo writes what the file name says (PNG, OpenEXR) or refuses ----
# (checked before any device is opened, so this runs without a GPU)
if [ -n "$demo" ]; then
    for args in "--out $work/out.jpg" "--figure $work/fig.tif" "--exr $work/x.png"; do
        file=${args#* }
        run "$demo" $args
        result demo:extension $([ $rc -eq 2 ] && grep -qF -- "$file" "$err" && [ ! -e "$file" ] &&
            echo 1 || echo 0) \
            "btf-demo $args exits $rc, stderr '$(head -c 120 "$err")' (want 2 naming the file, nothing written)"
    done
fi

# ---- progress only on a terminal; --json is JSON ----
# (the contact sheet: one small file, where a dataset is thousands)
run "$btf" synth --contact-sheet "$work/sheet.png" --size 8
result synth:progress $([ $rc -eq 0 ] && [ ! -s "$err" ] && grep -q 'wrote' "$out" && echo 1 || echo 0) \
    "btf synth with stderr not a terminal: exit $rc, stderr '$(head -c 120 "$err")' (want 0, empty)"
run "$btf" synth --contact-sheet "$work/sheet.png" --size 8 --json
ok=0
if [ $rc -eq 0 ] && [ ! -s "$err" ]; then
    if command -v python3 > /dev/null; then
        python3 -c 'import json,sys; d = json.load(sys.stdin); assert d["materials"] > 0' < "$out" && ok=1
    else
        grep -q '^{.*"materials": [1-9].*}$' "$out" && ok=1
    fi
fi
result synth:--json $ok "btf synth --json: one JSON object on stdout (got '$(head -c 120 "$out")')"
run "$btf" synth --contact-sheet "$work/sheet.png" --size 8 --quiet
result synth:--quiet $([ $rc -eq 0 ] && [ ! -s "$out" ] && [ ! -s "$err" ] && echo 1 || echo 0) \
    "btf synth --quiet prints nothing"

# ---- --quiet: nothing but errors (and requested output) for every command ----
run "$btf" synth --material stone --size 8 --out "$work/stone8" --quiet
result synth:--quiet $([ $rc -eq 0 ] && [ ! -s "$out" ] && [ ! -s "$err" ] && echo 1 || echo 0) \
    "btf synth --material stone --size 8 --quiet: exit $rc, prints '$(head -c 120 "$out" "$err")'"
for shard in 0 1; do
    run "$btf" fit "$work/stone8" -o "$work/s$shard.exr" --views $shard --threads 1 --quiet
    result fit:--quiet $([ $rc -eq 0 ] && [ ! -s "$out" ] && [ ! -s "$err" ] && echo 1 || echo 0) \
        "btf fit --quiet: exit $rc, prints '$(head -c 200 "$out" "$err")' (want nothing)"
done
run "$btf" fit "$work/stone8" -o "$work/s2.exr" --views 2 --threads 1 --quiet --json
result fit:--json $([ $rc -eq 0 ] && grep -q '^{"material":' "$out" && [ ! -s "$err" ] && echo 1 || echo 0) \
    "btf fit --quiet --json: exit $rc, stdout '$(head -c 120 "$out")' (want the JSON report)"
run "$btf" merge "$work/s0.exr" "$work/s1.exr" -o "$work/merged.exr" --quiet
result merge:--quiet $([ $rc -eq 0 ] && [ ! -s "$out" ] && [ ! -s "$err" ] && echo 1 || echo 0) \
    "btf merge --quiet: exit $rc, prints '$(head -c 200 "$out" "$err")' (want nothing)"

# ---- progress on a terminal: one line for the whole run ----
# (tests/pty_run.py runs a command on a pseudo-terminal; the bar is the last
# carriage-return segment of a line: one line ends with the finished bar)
here=$(cd "$(dirname "$0")" && pwd)
if command -v python3 > /dev/null; then
    tty_run() { python3 "$here/pty_run.py" "$@" > "$out" 2>&1; rc=$?; }
    bar_lines() { # LABEL: lines whose last segment is a LABEL bar
        tr -d '\033' < "$out" | awk -v l="$1 [" -F '\r' '{ s = $NF; if (s == "" && NF > 1) s = $(NF - 1);
            sub(/^\[K/, "", s); if (index(s, l) == 1) n++ } END { print n + 0 }'
    }
    tty_run "$btf" fit "$work/stone8" -o "$work/tty.exr" --threads 1
    ok=0
    [ $rc -eq 0 ] && [ "$(bar_lines fit)" -eq 1 ] && grep -q '81/81 views done' "$out" &&
        grep -q 'view 0, 0/81 views done' "$out" && grep -q 'k texels/s' "$out" &&
        ! grep -qE 'view [0-9]+/[0-9]+ \[' "$out" && grep -q 'view  80 (theta' "$out" && ok=1
    result fit:progress $ok "btf fit on a terminal: exit $rc, $(bar_lines fit) finished bars (want one line for the run, views from 0, texels/s)"
    tty_run "$btf" eval "$work/tty.exr" "$work/stone8" --threads 1
    result eval:progress $([ $rc -eq 0 ] && [ "$(bar_lines eval)" -eq 1 ] &&
        grep -q '81/81 views done' "$out" && echo 1 || echo 0) \
        "btf eval on a terminal: exit $rc, $(bar_lines eval) finished bars (want a progress line)"
    tty_run "$btf" synth --material stone --size 8 --out "$work/tty8"
    first=$(tr '\r' '\n' < "$out" | grep -m1 'synth \[')
    result synth:eta $([ $rc -eq 0 ] && [[ $first == *"ETA --"* ]] && echo 1 || echo 0) \
        "btf synth's first progress line '$first' (want the ETA withheld at the start)"
    rm -rf "$work/tty8" "$work/tty.exr"
fi

# ---- the contact sheet's captions stay over their own column ----
if command -v python3 > /dev/null; then
    run "$btf" synth --contact-sheet "$work/sheet32.png" --size 32 --quiet
    # captions in rows 0-13, the first material's tiles through row 14 + 4 + 16
    ok=0
    [ $rc -eq 0 ] && python3 "$here/png_check.py" captions "$work/sheet32.png" 14 34 > "$out" 2>&1 && ok=1
    result synth:sheet-labels $ok "btf synth --contact-sheet --size 32: $(head -c 200 "$out")"
fi

# ---- messages: singulars, a reversed range, the devices there are ----
run "$btf" merge "$work/s0.exr" -o "$work/one.exr"
result merge:plural $([ $rc -eq 0 ] && grep -q 'from 1 shard$' "$out" && echo 1 || echo 0) \
    "btf merge of one shard says '$(head -c 120 "$out")' (want 'from 1 shard')"
run "$btf" eval "$work/s0.exr" "$work/stone8"
result eval:plural $([ $rc -eq 0 ] && head -1 "$out" | grep -q ', 1 view$' && echo 1 || echo 0) \
    "btf eval of a 1-view material says '$(head -1 "$out")' (want ', 1 view')"
run "$btf" fit "$work/stone8" -o "$work/r.exr" --views 5-2
result fit:reversed $([ $rc -eq 2 ] && grep -q '5-2 is reversed' "$err" && ! grep -q outside "$err" &&
    echo 1 || echo 0) "btf fit --views 5-2 says '$(head -c 160 "$err")' (want exit 2, 'reversed')"
if [ -n "$demo" ]; then
    # the material line comes before any device is opened; the device is not there
    run "$demo" --material procedural --lobes 1 --device no-such-gpu --out "$work/x.png"
    result demo:plural $(grep -q ' 1 lobe,' "$out" && echo 1 || echo 0) \
        "btf-demo with a 1-lobe material says '$(head -c 200 "$out")' (want '1 lobe,')"
    if ! grep -q 'no Vulkan device' "$err"; then
        result demo:device $([ $rc -eq 1 ] && grep -q "no-such-gpu.*; found [1-9][0-9]*: '" "$err" &&
            echo 1 || echo 0) \
            "btf-demo --device no-such-gpu says '$(head -c 200 "$err")' (want exit 1 and the devices found)"
    fi
fi

# ---- btf-demo --help gives the defaults of the view ----
if [ -n "$demo" ]; then
    run "$demo" --help
    result demo:help-defaults $(grep -q -- '--light 50,120' "$out" && grep -q -- '--camera 25,90' "$out" &&
        grep -q 'theta is the angle from +z' "$out" && echo 1 || echo 0) \
        "btf-demo --help names no default light (50,120), camera (25,90) or angle frame"
fi

# ---- btf-demo --patch keeps a non-square capture's aspect (64x43) ----
if [ -n "$demo" ] && command -v python3 > /dev/null && [ -d "$here/data/rti/loewenkopf" ]; then
    run "$btf" fit "$here/data/rti/loewenkopf" -o "$work/lk.exr" --threads 2 --quiet
    result fit:loewenkopf $([ $rc -eq 0 ] && echo 1 || echo 0) "btf fit loewenkopf: exit $rc $(head -c 160 "$err")"
    run "$demo" --material "$work/lk.exr" --patch --camera 0,0 --size 128 --out "$work/lk.png" --quiet
    if [ $rc -eq 0 ]; then
        # head-on, the drawn patch is a rectangle of the capture's aspect
        python3 "$here/png_check.py" aspect "$work/lk.png" "$(awk 'BEGIN { print 64 / 43 }')" > "$out" 2>&1
        result demo:aspect $([ $? -eq 0 ] && echo 1 || echo 0) "btf-demo --patch on a 64x43 material: $(cat "$out")"
    elif ! grep -q 'no Vulkan device' "$err"; then
        result demo:aspect 0 "btf-demo --patch --material lk.exr exits $rc: $(head -c 160 "$err")"
    fi
fi

# ---- btf-demo --bench: a label over every column of its table ----
if [ -n "$demo" ]; then
    run "$demo" --material procedural --lobes 1 --bench --size 32 --frames 1
    if [ $rc -eq 0 ]; then
        # every value but the variant's name ends where a header label ends
        bad=$(awk '/^  variant / { h = $0; next }
            h != "" && /^  [a-z_]+ +[0-9]/ {
                n = split(h, c, ""); delete ends
                for (i = 1; i <= n; i++) if (c[i] != " " && (i == n || c[i + 1] == " ")) ends[i] = 1
                m = split($0, d, ""); first = 1
                for (i = 1; i <= m; i++) if (d[i] != " " && (i == m || d[i + 1] == " ")) {
                    if (!first && !(i in ends)) { print; break }
                    first = 0
                } }' "$out")
        result demo:bench-labels $([ -z "$bad" ] && grep -q '^  variant ' "$out" && echo 1 || echo 0) \
            "btf-demo --bench: columns without a label in '$(head -c 160 <<< "$bad")'"
    elif ! grep -q 'no Vulkan device' "$err"; then
        result demo:bench-labels 0 "btf-demo --bench exits $rc: $(head -c 160 "$err")"
    fi
fi

echo "checked btf, $(echo $commands | wc -w) subcommands${demo:+ and btf-demo}: $failures failures, $gaps known gaps"
[ $failures -eq 0 ] && rm -rf "$work"
[ $failures -eq 0 ]
