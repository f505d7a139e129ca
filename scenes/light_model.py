#!/usr/bin/env python3
"""Write a lit copy of a binary glTF model: a floor under its bounding box and a square lamp
above it, so that a model exported without lights (most of the Khronos samples, CAD exports)
renders with trirad's emitters.

    python3 scenes/light_model.py IN.glb OUT.glb [--emission 8] [--lamp-size 0.35]

The floor is a Lambertian square (reflectance 0.6) three times the model's larger horizontal
extent, at the bottom of its box (glTF's +Y up); the lamp is a square of `--lamp-size` times
that extent, facing down, half the model's height above its top, with radiance `--emission`
(emissiveFactor 1 and KHR_materials_emissive_strength). The model's own nodes, materials and
cameras are kept. Standard library only.
"""

import argparse
import json
import struct


def mat_mul(a, b):
    """Product of two column-major 4x4 matrices (glTF's layout)."""
    return [sum(a[k * 4 + r] * b[c * 4 + k] for k in range(4)) for c in range(4) for r in range(4)]


def trs_matrix(node):
    """A node's local matrix from `matrix` or translation/rotation/scale."""
    if "matrix" in node:
        return list(node["matrix"])
    tx, ty, tz = node.get("translation", [0, 0, 0])
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    sx, sy, sz = node.get("scale", [1, 1, 1])
    r = [
        1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w), 0,
        2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w), 0,
        2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y), 0,
        0, 0, 0, 1,
    ]
    s = [sx, 0, 0, 0, 0, sy, 0, 0, 0, 0, sz, 0, 0, 0, 0, 1]
    t = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, tx, ty, tz, 1]
    return mat_mul(t, mat_mul(r, s))


def apply(m, p):
    return [m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r] for r in range(3)]


def world_bounds(doc):
    """Bounds of every mesh's POSITION box corners under the default scene's transforms."""
    lo, hi = [float("inf")] * 3, [float("-inf")] * 3
    scene = doc["scenes"][doc.get("scene", 0)]
    stack = [(n, [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], 0) for n in scene["nodes"]]
    while stack:
        n, parent, depth = stack.pop()
        if depth > 64:
            raise SystemExit("node tree deeper than 64")
        node = doc["nodes"][n]
        m = mat_mul(parent, trs_matrix(node))
        if "mesh" in node:
            for prim in doc["meshes"][node["mesh"]]["primitives"]:
                acc = doc["accessors"][prim["attributes"]["POSITION"]]
                a, b = acc["min"], acc["max"]
                for i in range(8):
                    c = [b[k] if i >> k & 1 else a[k] for k in range(3)]
                    w = apply(m, c)
                    lo = [min(lo[k], w[k]) for k in range(3)]
                    hi = [max(hi[k], w[k]) for k in range(3)]
        stack.extend((c, m, depth + 1) for c in node.get("children", []))
    return lo, hi


def add_quad(doc, blob, corners, material, name):
    """Append a quad (counter-clockwise seen from its front) as a new mesh and node."""
    verts = b"".join(struct.pack("<3f", *c) for c in corners)
    index = struct.pack("<6H", 0, 1, 2, 0, 2, 3) + b"\0\0"
    views = doc.setdefault("bufferViews", [])
    accessors = doc.setdefault("accessors", [])
    base = len(blob)
    blob += verts + index
    views.append({"buffer": 0, "byteOffset": base, "byteLength": len(verts)})
    views.append({"buffer": 0, "byteOffset": base + len(verts), "byteLength": 12})
    lo = [min(c[k] for c in corners) for k in range(3)]
    hi = [max(c[k] for c in corners) for k in range(3)]
    accessors.append({"bufferView": len(views) - 2, "componentType": 5126, "count": 4, "type": "VEC3",
                      "min": lo, "max": hi})
    accessors.append({"bufferView": len(views) - 1, "componentType": 5123, "count": 6, "type": "SCALAR"})
    doc["meshes"].append({"name": name, "primitives": [
        {"attributes": {"POSITION": len(accessors) - 2}, "indices": len(accessors) - 1, "material": material}]})
    doc["nodes"].append({"name": name, "mesh": len(doc["meshes"]) - 1})
    doc["scenes"][doc.get("scene", 0)]["nodes"].append(len(doc["nodes"]) - 1)
    return blob


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--emission", type=float, default=8.0)
    ap.add_argument("--lamp-size", type=float, default=0.35)
    args = ap.parse_args()
    data = open(args.input, "rb").read()
    magic, _, _ = struct.unpack("<4sII", data[:12])
    if magic != b"glTF":
        raise SystemExit(f"{args.input}: not a binary glTF file")
    jlen, jtype = struct.unpack("<I4s", data[12:20])
    doc = json.loads(data[20:20 + jlen])
    rest = data[20 + jlen:]
    blob = bytearray()
    if len(rest) >= 8:
        blen, btype = struct.unpack("<I4s", rest[:8])
        if btype == b"BIN\0":
            blob = bytearray(rest[8:8 + blen])
    while len(blob) % 4:
        blob += b"\0"
    if not doc.get("buffers"):
        doc["buffers"] = [{"byteLength": 0}]
    lo, hi = world_bounds(doc)
    cx, cz = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[2] + hi[2])
    extent = max(hi[0] - lo[0], hi[2] - lo[2])
    height = hi[1] - lo[1]
    mats = doc.setdefault("materials", [])
    mats.append({"name": "lit-floor", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.6, 0.6, 1],
                                                                "metallicFactor": 0, "roughnessFactor": 1}})
    mats.append({"name": "lit-lamp", "emissiveFactor": [1, 1, 1],
                 "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": args.emission}},
                 "pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, 1], "metallicFactor": 0}})
    used = doc.setdefault("extensionsUsed", [])
    if "KHR_materials_emissive_strength" not in used:
        used.append("KHR_materials_emissive_strength")
    f = 1.5 * extent
    y = lo[1] - 1e-3 * max(extent, height)
    floor = [[cx - f, y, cz + f], [cx + f, y, cz + f], [cx + f, y, cz - f], [cx - f, y, cz - f]]
    blob = add_quad(doc, blob, floor, len(mats) - 2, "lit-floor")
    s = 0.5 * args.lamp_size * extent
    ly = hi[1] + 0.5 * height
    lamp = [[cx - s, ly, cz - s], [cx + s, ly, cz - s], [cx + s, ly, cz + s], [cx - s, ly, cz + s]]
    blob = add_quad(doc, blob, lamp, len(mats) - 1, "lit-lamp")
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["buffers"][0].pop("uri", None)
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    out = struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + 8 + len(blob))
    out += struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(blob), b"BIN\0") + bytes(blob)
    open(args.output, "wb").write(out)


if __name__ == "__main__":
    main()
