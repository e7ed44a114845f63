/* A 5x7 bitmap font for labels on the contact sheet (btf synth) and on
 * btf-demo's figure: internal to btfkit, not installed. Upper-case letters,
 * digits and - . : / = ( ) , + %; lower case draws as upper case; anything
 * else (space included) leaves a blank cell. Glyphs sit in 6x8 cells. */
#ifndef BTF_FONT5X7_H
#define BTF_FONT5X7_H

/* Draws `text` into an RGB float image (w x h, row 0 on top) with the cell's
 * top-left corner at (x, y), each font pixel a scale x scale square of
 * `color`. Pixels outside the image are skipped. */
void btf__font_draw(float *rgb, int w, int h, int x, int y, int scale, const char *text,
                    const float color[3]);

/* Width in pixels that btf__font_draw advances over `text`. */
int btf__font_width(const char *text, int scale);

#endif
