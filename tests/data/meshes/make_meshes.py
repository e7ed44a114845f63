#!/usr/bin/env python3
"""Writes btfkit's own test meshes (tests/data/meshes/README.md): a cushion,
two puffed squares sewn together at their edges, with UVs, normals and
(in some files) tangents, plus its mirrored-UV twin and a few bad files.
Plain Python 3 (standard library only); deterministic: the same bytes every
run. Usage: tests/data/meshes/make_meshes.py [OUT_DIR]"""
import base64
import json
import math
import os
import struct
import sys

N = 16          # quads along each side of each face (bad files: 4)
HEIGHT = 0.32   # half thickness at the centre
PINCH = 0.10    # how far the bulge pulls the sides in

def surface(s, t, side):
    """The cushion at parameters s, t in [0, 1] on side +1 (top, facing +z)
    or -1 (bottom): a square puffed by b = (1 - x^2)(1 - y^2)."""
    x0, y0 = 2.0 * s - 1.0, 2.0 * t - 1.0
    b = max(0.0, (1.0 - x0 * x0) * (1.0 - y0 * y0))
    z = side * HEIGHT * b ** 0.55
    return (x0 * (1.0 - PINCH * b), y0 * (1.0 - PINCH * b), z)

def sub(a, b):
    return tuple(p - q for p, q in zip(a, b))

def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

def dot(a, b):
    return sum(p * q for p, q in zip(a, b))

def unit(a):
    l = math.sqrt(dot(a, a))
    return tuple(p / l for p in a)

def build(mirror, N=N):
    """Vertices (position, normal, tangent xyzw, uv with v = 0 at the image's
    top row, as glTF and btf_vk have it) and triangles. mirror: x -> -x for
    the geometry only, the UVs kept: the twin's UV layout is mirrored."""
    verts, tris = [], []
    eps = 1e-4
    for side in (1, -1):
        base = len(verts)
        for j in range(N + 1):
            for i in range(N + 1):
                s, t = i / N, j / N
                # top: u along +x, image top at +y; bottom (seen from -z):
                # u along -x so the bottom is not mirrored either.
                u = s if side > 0 else 1.0 - s
                v = 1.0 - t
                def P(ss, tt):
                    return surface(min(max(ss, 0.0), 1.0), min(max(tt, 0.0), 1.0), side)
                p = P(s, t)
                ds = sub(P(s + eps, t), P(s - eps, t))
                dt = sub(P(s, t + eps), P(s, t - eps))
                x0, y0 = 2.0 * s - 1.0, 2.0 * t - 1.0
                if i in (0, N) or j in (0, N):
                    # the seam, where the two faces meet: the normal points
                    # out (a corner: along the diagonal), tilted a little
                    # towards its face, as a sewn seam rounds
                    n = unit((x0 if i in (0, N) else 0.0, y0 if j in (0, N) else 0.0,
                              0.25 * side))
                else:
                    n = unit(cross(ds, dt))
                    if n[2] * side < 0.0:  # outward
                        n = tuple(-c for c in n)
                # dP/du and dP/dv from the parameters: du/ds = side, dv/dt = -1.
                dpdu = tuple(c * side for c in ds)
                dpdv = tuple(-c for c in dt)
                tn = sub(dpdu, tuple(dot(dpdu, n) * c for c in n))
                tn = unit(tn)
                # btf_vk / glTF: w * (n x t) points towards decreasing v. Each
                # face is a height field over the xy plane, its outside along
                # (0, 0, side): w from the orientation of (dP/du, dP/dv)
                # against it (the seam's horizontal normals would be ambiguous).
                w = 1.0 if dot((0.0, 0.0, side), cross(dpdu, dpdv)) < 0.0 else -1.0
                if mirror:
                    # the mirror image of the whole frame; the w that makes
                    # w * (n x t) point the same way along the surface flips
                    p, n, tn = (-p[0], p[1], p[2]), (-n[0], n[1], n[2]), (-tn[0], tn[1], tn[2])
                    w = -w
                verts.append((p, n, tn + (w,), (u, v)))
        for j in range(N):
            for i in range(N):
                a = base + j * (N + 1) + i
                b, c, d = a + 1, a + N + 1, a + N + 2
                quad = [(a, b, d), (a, d, c)]
                for tri in quad:
                    # counter-clockwise seen from outside
                    e = cross(sub(verts[tri[1]][0], verts[tri[0]][0]),
                              sub(verts[tri[2]][0], verts[tri[0]][0]))
                    if e[2] * side < 0.0:
                        tri = (tri[0], tri[2], tri[1])
                    tris.append(tri)
    return verts, tris

def write_ply(path, verts, tris):
    """ASCII PLY with per-vertex s, t (v up, as OBJ has it)."""
    with open(path, "w", newline="\n") as f:
        f.write("ply\nformat ascii 1.0\ncomment btfkit test mesh, written by "
                "tests/data/meshes/make_meshes.py\n")
        f.write("element vertex %d\n" % len(verts))
        for name in ("x", "y", "z", "nx", "ny", "nz", "s", "t"):
            f.write("property float %s\n" % name)
        f.write("element face %d\nproperty list uchar int vertex_indices\nend_header\n"
                % len(tris))
        for p, n, _, uv in verts:
            f.write(" ".join(fmt(c) for c in p + n + (uv[0], 1.0 - uv[1])) + "\n")
        for tri in tris:
            f.write("3 %d %d %d\n" % tri)

def fmt(x):
    return "%.6f" % x

def write_obj(path, verts, tris, uvs=True, faces=True):
    with open(path, "w", newline="\n") as f:
        f.write("# btfkit test mesh, written by tests/data/meshes/make_meshes.py\n")
        f.write("o cushion\n")
        for p, _, _, _ in verts:
            f.write("v %s %s %s\n" % tuple(fmt(c) for c in p))
        if uvs:
            for _, _, _, uv in verts:
                # OBJ's v points up (v = 0 at the image's bottom row).
                f.write("vt %s %s\n" % (fmt(uv[0]), fmt(1.0 - uv[1])))
        for _, n, _, _ in verts:
            f.write("vn %s %s %s\n" % tuple(fmt(c) for c in n))
        if faces:
            for tri in tris:
                k = [i + 1 for i in tri]
                if uvs:
                    f.write("f %d/%d/%d %d/%d/%d %d/%d/%d\n" % (k[0], k[0], k[0], k[1], k[1],
                                                               k[1], k[2], k[2], k[2]))
                else:
                    f.write("f %d//%d %d//%d %d//%d\n" % (k[0], k[0], k[1], k[1], k[2], k[2]))
        else:
            # lines only: no triangles to draw
            for tri in tris[:8]:
                f.write("l %d %d\n" % (tri[0] + 1, tri[1] + 1))

def gltf_doc(verts, tris, tangents, matrix=None):
    """A glTF 2.0 document (dict) and its binary buffer."""
    q = lambda x: struct.unpack("<f", struct.pack("<f", x))[0]
    blobs, views, accessors = [], [], []
    offset = 0
    def add(data, comp, count, typ, target, minmax=None):
        nonlocal offset
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data),
                      "target": target})
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": count,
               "type": typ}
        if minmax:
            acc["min"], acc["max"] = minmax
        accessors.append(acc)
        blobs.append(data)
        offset += len(data)
        while offset % 4:
            blobs.append(b"\0")
            offset += 1
        return len(accessors) - 1
    pos = [v[0] for v in verts]
    lo = [min(q(p[i]) for p in pos) for i in range(3)]
    hi = [max(q(p[i]) for p in pos) for i in range(3)]
    attrs = {}
    attrs["POSITION"] = add(b"".join(struct.pack("<3f", *p) for p in pos), 5126, len(verts),
                            "VEC3", 34962, (lo, hi))
    attrs["NORMAL"] = add(b"".join(struct.pack("<3f", *v[1]) for v in verts), 5126, len(verts),
                          "VEC3", 34962)
    if tangents:
        attrs["TANGENT"] = add(b"".join(struct.pack("<4f", *v[2]) for v in verts), 5126,
                               len(verts), "VEC4", 34962)
    attrs["TEXCOORD_0"] = add(b"".join(struct.pack("<2f", *v[3]) for v in verts), 5126,
                              len(verts), "VEC2", 34962)
    idx = add(b"".join(struct.pack("<3I", *t) for t in tris), 5125, 3 * len(tris), "SCALAR",
              34963)
    buf = b"".join(blobs)
    node = {"mesh": 0, "name": "cushion"}
    if matrix is not None:
        node["matrix"] = matrix
    doc = {
        "asset": {"version": "2.0", "generator": "btfkit tests/data/meshes/make_meshes.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [node],
        "meshes": [{"name": "cushion", "primitives": [{"attributes": attrs, "indices": idx,
                                                       "mode": 4}]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(buf)}],
    }
    return doc, buf

def write_gltf(path, verts, tris, tangents, matrix=None):
    doc, buf = gltf_doc(verts, tris, tangents, matrix)
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64," +
                                base64.b64encode(buf).decode("ascii"))
    with open(path, "w", newline="\n") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
        f.write("\n")

def glb_bytes(verts, tris, tangents):
    doc, buf = gltf_doc(verts, tris, tangents)
    js = json.dumps(doc, sort_keys=True).encode("ascii")
    js += b" " * ((4 - len(js) % 4) % 4)
    buf += b"\0" * ((4 - len(buf) % 4) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(buf),
                                                                      0x004E4942) + buf
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body

def mat_apply(m, p, w):
    """Column-major 4x4 m (glTF) times (p, w), xyz."""
    return tuple(sum(m[4 * k + r] * (p[k] if k < 3 else w) for k in range(4)) for r in range(3))

def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
    verts, tris = build(mirror=False)
    twin, twin_tris = build(mirror=True)
    write_obj(os.path.join(out, "cushion.obj"), verts, tris)
    write_ply(os.path.join(out, "cushion.ply"), verts, tris)
    write_gltf(os.path.join(out, "cushion.gltf"), verts, tris, tangents=True)
    write_gltf(os.path.join(out, "cushion_notangents.gltf"), verts, tris, tangents=False)
    write_obj(os.path.join(out, "cushion_mirrored.obj"), twin, twin_tris)
    write_gltf(os.path.join(out, "cushion_mirrored.gltf"), twin, twin_tris, tangents=True)
    # The cushion again, its vertices stored under a node transform with
    # non-uniform scale, a rotation and a translation: positions are stored
    # by M^-1, normals by M^T (the inverse of the inverse transpose),
    # tangents by M^-1, so that importing (M applied) gives cushion.gltf back.
    sx, sy, sz, ang = 2.0, 0.5, 1.25, math.radians(30.0)
    c, s = math.cos(ang), math.sin(ang)
    # M = T * Rz * S, column-major
    m = [c * sx, s * sx, 0.0, 0.0, -s * sy, c * sy, 0.0, 0.0, 0.0, 0.0, sz, 0.0,
         0.3, -0.2, 0.1, 1.0]
    minv_lin = lambda p: ((c * p[0] + s * p[1]) / sx, (-s * p[0] + c * p[1]) / sy, p[2] / sz)
    mt_lin = lambda n: ((c * n[0] + s * n[1]) * sx, (-s * n[0] + c * n[1]) * sy, n[2] * sz)
    stored = []
    for p, n, t, uv in verts:
        ps = minv_lin((p[0] - 0.3, p[1] + 0.2, p[2] - 0.1))
        ns = unit(mt_lin(n))
        ts = unit(minv_lin(t[:3]))
        stored.append((ps, ns, ts + (t[3],), uv))
    write_gltf(os.path.join(out, "cushion_node.gltf"), stored, tris, tangents=True, matrix=m)
    # Bad files (the small cushion, but for the truncated one).
    small, small_tris = build(mirror=False, N=4)
    glb = glb_bytes(verts, tris, tangents=True)
    with open(os.path.join(out, "bad_truncated.glb"), "wb") as f:
        f.write(glb[: len(glb) // 2])
    write_obj(os.path.join(out, "bad_no_uvs.obj"), small, small_tris, uvs=False)
    write_obj(os.path.join(out, "bad_no_triangles.obj"), small, small_tris, faces=False)
    with open(os.path.join(out, "bad_nan.obj"), "w", newline="\n") as f:
        f.write("# a triangle with a NaN position\n")
        f.write("v 0 0 0\nv 1 0 0\nv nan 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n")
        f.write("f 1/1 2/2 3/3\n")

if __name__ == "__main__":
    main()
