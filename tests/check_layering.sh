#!/usr/bin/env bash
# The layering rules of docs/architecture.md, checked on the tree and on the
# built library:
#  1. fit/src holds only the concept folders the architecture names;
#  2. no include cycle among the sources of fit/, lib/ and demo/;
#  3. no two object files of libbtf_fit call each other, directly or around a
#     longer loop: every module depends only on modules below it;
#  4. the tools, the demo and the consumer example include no private header
#     of fit/src (they use the library as any user would).
# tsort(1) finds the loops: it exits non-zero and names the files of one.
#
# usage: check_layering.sh SOURCE_DIR LIBBTF_FIT_ARCHIVE
# Exit: 0 pass, 1 fail.
set -uo pipefail
shopt -s nullglob

src=$(realpath "$1") archive=$2
fail=0
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# 1. The top level of fit/src.
allowed=" compress core dataset fit image material model reference sampling synth "
for entry in "$src"/fit/src/*; do
    name=$(basename "$entry")
    if [ ! -d "$entry" ] || [[ "$allowed" != *" $name "* ]]; then
        echo "FAIL: fit/src/$name is not one of the concept folders:$allowed"
        fail=1
    fi
done

# 2. Include edges "includer included", resolved the way the build resolves
#    them: next to the includer first, then the include directories.
search_dirs=("$src/fit/src" "$src/fit/include" "$src/fit/tools" "$src/lib/src" "$src/lib/include"
             "$src/demo/src")
while IFS= read -r file; do
    dir=$(dirname "$file")
    grep -o '^#include "[^"]*"' "$file" | sed 's/^#include "//; s/"$//' | while IFS= read -r inc; do
        for d in "$dir" "${search_dirs[@]}"; do
            if [ -f "$d/$inc" ]; then
                # string operations, not realpath: one process per edge made this slow
                target="$d/$inc"
                [[ "$inc" == *..* ]] && target=$(realpath "$target")
                echo "${file#"$src"/} ${target#"$src"/}"
                break
            fi
        done
    done
done < <(find "$src/fit" "$src/lib" "$src/demo" -name '*.[ch]' | sort) > "$work/includes"
if ! tsort "$work/includes" > /dev/null 2> "$work/include_loop"; then
    echo "FAIL: include cycle:"
    cat "$work/include_loop"
    fail=1
else
    echo "include graph: $(wc -l < "$work/includes") edges, no cycle"
fi

# 3. Object edges "caller callee": a member's undefined symbol that another
#    member defines.
nm -A "$archive" 2> /dev/null | awk '
    { n = split($1, path, ":"); member = path[n - 1] }
    NF == 3 && $2 ~ /^[TDBRC]$/ { print "D", member, $3 }
    $2 == "U" { print "U", member, $NF }' > "$work/symbols"
awk '$1 == "D" { def[$3] = $2 }
     $1 == "U" { want[NR] = $2 " " $3 }
     END { for (k in want) { split(want[k], x, " ");
                             if ((x[2] in def) && def[x[2]] != x[1]) print x[1], def[x[2]] } }' \
    "$work/symbols" | sort -u > "$work/calls"
if [ ! -s "$work/calls" ]; then
    echo "FAIL: no call edges read from $archive (nm missing or not an archive?)"
    fail=1
elif ! tsort "$work/calls" > /dev/null 2> "$work/call_loop"; then
    echo "FAIL: modules of libbtf_fit that call each other:"
    cat "$work/call_loop"
    fail=1
else
    echo "module graph: $(wc -l < "$work/calls") call edges between object files, no cycle"
fi

# 4. Private headers outside the library.
for d in fit/tools demo/src tests/consumer; do
    [ -d "$src/$d" ] || continue
    while IFS= read -r line; do
        echo "FAIL: $line includes a private header of fit/src"
        fail=1
    done < <(grep -rnE '^#include "(core|image|dataset|sampling|model|fit|material|reference|compress|synth)/' \
                 "$src/$d" --include='*.[ch]' --include='*.cpp' | sed "s|^$src/||")
done

[ $fail -eq 0 ] && echo "layering: ok"
exit $fail
