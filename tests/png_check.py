#!/usr/bin/env python3
"""Checks on PNGs the programs write (8-bit RGB), for test_cli_conventions.sh.

png_check.py captions SHEET.png HEADER_ROWS TILE_ROW
    a `btf synth --contact-sheet`: no column caption reaches into the next
    column. The tiles' spans are read from a row through the first
    material's tiles; halfway between two tiles, the caption band above
    them must hold no text pixel.
png_check.py aspect IMAGE.png WANT
    the box of the pixels that differ from the corner pixel has the aspect
    (width / height) WANT within 5%.
Exit: 0 pass, 1 fail."""
import struct, sys, zlib

def read_png(path):
    data = open(path, 'rb').read()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', 'not a PNG'
    pos, idat = 8, b''
    while pos < len(data):
        n, kind = struct.unpack('>I4s', data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b'IHDR':
            w, h, depth, ctype = struct.unpack('>IIBB', body[:10])
            assert depth == 8 and ctype == 2, 'expects 8-bit RGB'
        elif kind == b'IDAT':
            idat += body
        pos += 12 + n
    raw, stride, rows, prev = zlib.decompress(idat), 3 * w, [], bytearray(3 * w)
    for y in range(h):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - 3] if i >= 3 else 0
            b, c = prev[i], prev[i - 3] if i >= 3 else 0
            if f == 1: line[i] = (line[i] + a) & 255
            elif f == 2: line[i] = (line[i] + b) & 255
            elif f == 3: line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return w, h, rows

mode, path = sys.argv[1], sys.argv[2]
w, h, rows = read_png(path)
if mode == 'aspect':
    want, bg = float(sys.argv[3]), rows[0][0:3]
    xs, ys = [], []
    for y in range(h):
        for x in range(w):
            if rows[y][3 * x:3 * x + 3] != bg:
                xs.append(x)
                ys.append(y)
    if not xs:
        print(f'{path}: blank'); sys.exit(1)
    bw, bh = max(xs) - min(xs) + 1, max(ys) - min(ys) + 1
    print(f'{path}: drawn box {bw} x {bh}, aspect {bw / bh:.3f} (want {want:.3f})')
    sys.exit(0 if abs(bw / bh / want - 1) < 0.05 else 1)
header, tile_row = int(sys.argv[3]), int(sys.argv[4])
bg = rows[0][0]
lit = lambda y, x: max(rows[y][3 * x:3 * x + 3]) > bg + 40
spans, x = [], 64  # the tiles right of the row labels
while x < w:
    if max(rows[tile_row][3 * x:3 * x + 3]) != bg:
        x0 = x
        while x < w and max(rows[tile_row][3 * x:3 * x + 3]) != bg:
            x += 1
        spans.append((x0, x))
    x += 1
bad = [((a[1] + b[0]) // 2) for a, b in zip(spans, spans[1:])
       if any(lit(y, (a[1] + b[0]) // 2) for y in range(header))]
print(f'{path}: {len(spans)} tiles, captions crossing into the next column at x = {bad}')
sys.exit(1 if bad or len(spans) < 2 else 0)
