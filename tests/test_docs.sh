#!/usr/bin/env bash
# The API reference builds from the configured Doxyfile (into a scratch
# directory, so the build tree's docs/ is left alone), has a page per public
# header carrying that header's opening comment, lists every public function,
# and Doxygen reports nothing about the headers themselves.
#
# usage: test_docs.sh DOXYGEN DOXYFILE WORK_DIR HEADER...
# Exit: 0 pass, 1 fail.
set -uo pipefail

doxygen=$1 doxyfile=$2 work=$3
shift 3
rm -rf "$work"
mkdir -p "$work"
fail=0

{ cat "$doxyfile"; echo "OUTPUT_DIRECTORY = $work"; echo "WARN_LOGFILE = $work/warnings.log"; } |
    "$doxygen" - > "$work/doxygen.log" 2>&1 || { cat "$work/doxygen.log"; echo "FAIL: doxygen"; exit 1; }
html=$work/html
[ -f "$html/index.html" ] || { echo "FAIL: no index.html"; exit 1; }

functions=0
for h in "$@"; do
    name=$(basename "$h")
    # Doxygen's file page name: '_' doubled, '.' as '_8'.
    page=$html/$(echo "$name" | sed 's/_/__/g; s/\./_8/g').html
    if [ ! -f "$page" ]; then
        echo "FAIL: no page for $name"
        fail=1
        continue
    fi
    text=$(sed 's/<[^>]*>//g' "$page")
    # The opening comment's first words (after "/* ") must be the page's description.
    intro=$(head -1 "$h" | sed 's|^/\* *||' | cut -c1-40)
    grep -qF "$intro" <<< "$text" || { echo "FAIL: $name: page lacks its description '$intro'"; fail=1; }
    for f in $(grep -oE '\bbtf_[a-z0-9_]+\(' "$h" | tr -d '(' | sort -u); do
        functions=$((functions + 1))
        grep -qw "$f" <<< "$text" || { echo "FAIL: $name: $f missing from the reference"; fail=1; }
    done
done
if grep -E '\.h:[0-9]+: warning' "$work/warnings.log"; then
    echo "FAIL: doxygen warnings on the public headers (above)"
    fail=1
fi
echo "reference: $# headers, $functions functions, $(ls "$html" | wc -l) files"
[ $fail -eq 0 ] && rm -rf "$work"
exit $fail
