#!/bin/sh
# Doxygen INPUT_FILTER for btfkit's headers (docs/Doxyfile.in): they are
# commented in plain C, so turn
#   the header's opening comment            into the file's documentation,
#   a comment on its own line               into the next declaration's,
#   a comment after a member or enumerator  into that member's (/**< */),
# and leave the "---- section ----" rulers and #endif comments alone.
# Markdown pages pass through unchanged.
case "$1" in
*.h) ;;
*) exec cat "$1" ;;
esac
exec sed \
    -e '1s|^/\* |/** @file\n * |' \
    -e '1!{/^[[:space:]]*\/\* ----/!s|^\([[:space:]]*\)/\*\([^*]\)|\1/**\2|}' \
    -e 's|\([;,{]\)\([[:space:]]*\)/\*\([^*<]\)|\1\2/**<\3|' \
    "$1"
