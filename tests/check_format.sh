#!/usr/bin/env bash
# The sources follow .clang-format: clang-format would change nothing in any
# C, C++ or header file of fit/, lib/, demo/ and tests/. Skipped (exit 77)
# where clang-format is not installed: it is not among the packages the build
# needs (Debian's clang-format package brings it).
#
# usage: check_format.sh SOURCE_DIR
# Exit: 0 pass, 1 fail, 77 skipped.
set -uo pipefail
cd "$1" || exit 1
command -v clang-format > /dev/null || { echo "clang-format not installed: skipped"; exit 77; }
mapfile -t files < <(find fit lib demo tests -name '*.[ch]' -o -name '*.cpp' | sort)
if ! clang-format --dry-run --Werror "${files[@]}" 2> "${TMPDIR:-/tmp}/btf-format.$$"; then
    grep -o '^[^:]*:[0-9]*' "${TMPDIR:-/tmp}/btf-format.$$" | sort -u | head -40
    rm -f "${TMPDIR:-/tmp}/btf-format.$$"
    echo "FAIL: the files above differ from .clang-format (run clang-format -i on them)"
    exit 1
fi
rm -f "${TMPDIR:-/tmp}/btf-format.$$"
echo "format: ${#files[@]} files follow .clang-format ($(clang-format --version))"
