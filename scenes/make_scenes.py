#!/usr/bin/env python3
"""Writes trirad's sample scenes as self-contained glTF 2.0 files (one buffer as a base64 data
URI each), next to this script: python3 scenes/make_scenes.py

Conventions (DESIGN.md, "Scene conventions"): every flat face is one quad written as the two
triangles (0,1,2), (0,2,3), counter-clockwise seen from its front, so the importer merges it
back into one input patch. Surfaces are one-sided; Lambertian materials say metallicFactor 0
and roughnessFactor 1; glossy ones carry extras.glossy; emitters use emissiveFactor (at most 1)
times KHR_materials_emissive_strength. Y is up, units are metres.
"""

import base64
import json
import math
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def add(a, b):
    return [a[i] + b[i] for i in range(3)]


def scale(a, s):
    return [x * s for x in a]


def dot(a, b):
    return sum(a[i] * b[i] for i in range(3))


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def normalize(a):
    n = math.sqrt(dot(a, a))
    return [x / n for x in a]


def facing(corners, normal):
    """The quad's corners ordered counter-clockwise seen from the side `normal` points to."""
    n = cross(sub(corners[1], corners[0]), sub(corners[2], corners[0]))
    if dot(n, normal) < 0:
        corners = [corners[0], corners[3], corners[2], corners[1]]
    return corners


def rect(centre, u, v, normal):
    """The quad centre ± u ± v, facing `normal`."""
    c = centre
    corners = [sub(sub(c, u), v), sub(add(c, u), v), add(add(c, u), v), add(sub(c, u), v)]
    return facing(corners, normal)


def box(sx, sy, sz, bottom=False):
    """Outward faces of a box of size sx, sy, sz standing on y = 0, centred on the y axis.

    The bottom face is left out unless asked for: standing on a floor it would face the floor
    at distance zero, and nothing can see it.
    """
    hx, hz = sx / 2, sz / 2
    faces = {
        "top": rect([0, sy, 0], [hx, 0, 0], [0, 0, hz], [0, 1, 0]),
        "+x": rect([hx, sy / 2, 0], [0, sy / 2, 0], [0, 0, hz], [1, 0, 0]),
        "-x": rect([-hx, sy / 2, 0], [0, sy / 2, 0], [0, 0, hz], [-1, 0, 0]),
        "+z": rect([0, sy / 2, hz], [hx, 0, 0], [0, sy / 2, 0], [0, 0, 1]),
        "-z": rect([0, sy / 2, -hz], [hx, 0, 0], [0, sy / 2, 0], [0, 0, -1]),
    }
    if bottom:
        faces["bottom"] = rect([0, 0, 0], [hx, 0, 0], [0, 0, hz], [0, -1, 0])
    return faces


def yaw(degrees):
    """Quaternion (x, y, z, w) of a rotation about +Y."""
    h = math.radians(degrees) / 2
    return [0.0, math.sin(h), 0.0, math.cos(h)]


def look_at_quaternion(eye, target, up=(0, 1, 0)):
    """Quaternion turning a glTF camera (looking down -Z, Y up) to look from eye at target."""
    f = normalize(sub(target, eye))
    r = normalize(cross(f, list(up)))
    u = cross(r, f)
    b = scale(f, -1)
    # Rotation matrix with columns r, u, b.
    m = [[r[0], u[0], b[0]], [r[1], u[1], b[1]], [r[2], u[2], b[2]]]
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x = 0.25 * s, (m[2][1] - m[1][2]) / s
        y, z = (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        w, x = (m[2][1] - m[1][2]) / s, 0.25 * s
        y, z = (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        w, x = (m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s
        y, z = 0.25 * s, (m[1][2] + m[2][1]) / s
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        w, x = (m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s
        y, z = (m[1][2] + m[2][1]) / s, 0.25 * s
    return [x, y, z, w]


class Scene:
    """Collects meshes, materials, nodes and one binary buffer, and writes a .gltf file."""

    def __init__(self):
        self.bin = bytearray()
        self.views, self.accessors, self.meshes = [], [], []
        self.materials, self.nodes, self.cameras = [], [], []
        self.uses_strength = False

    def _view(self, data, target):
        while len(self.bin) % 4:
            self.bin.append(0)
        self.views.append({"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data), "target": target})
        self.bin += data
        return len(self.views) - 1

    def lambertian(self, name, rgb):
        return self.material(name, rgb)

    def material(self, name, base, emission=None, glossy=None, double_sided=False):
        m = {
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [base[0], base[1], base[2], 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
            },
        }
        if emission is not None:
            peak = max(emission)
            if peak > 1:
                m["emissiveFactor"] = [c / peak for c in emission]
                m["extensions"] = {"KHR_materials_emissive_strength": {"emissiveStrength": peak}}
                self.uses_strength = True
            else:
                m["emissiveFactor"] = list(emission)
        if glossy is not None:
            m["extras"] = {"glossy": glossy}
        if double_sided:
            m["doubleSided"] = True
        self.materials.append(m)
        return len(self.materials) - 1

    def primitive(self, quads, material):
        """A triangle primitive of quads (each 4 corners, counter-clockwise from the front)."""
        positions, indices = [], []
        for q in quads:
            base = len(positions)
            positions += q
            indices += [base, base + 1, base + 2, base, base + 2, base + 3]
        pos_view = self._view(b"".join(struct.pack("<3f", *p) for p in positions), 34962)
        idx_view = self._view(b"".join(struct.pack("<H", i) for i in indices), 34963)
        lo = [min(p[k] for p in positions) for k in range(3)]
        hi = [max(p[k] for p in positions) for k in range(3)]
        # min/max as stored (float32), as validators compare them with the data.
        lo = [struct.unpack("<f", struct.pack("<f", x))[0] for x in lo]
        hi = [struct.unpack("<f", struct.pack("<f", x))[0] for x in hi]
        self.accessors.append({"bufferView": pos_view, "componentType": 5126, "count": len(positions),
                               "type": "VEC3", "min": lo, "max": hi})
        self.accessors.append({"bufferView": idx_view, "componentType": 5123, "count": len(indices),
                               "type": "SCALAR"})
        return {"attributes": {"POSITION": len(self.accessors) - 2}, "indices": len(self.accessors) - 1,
                "material": material, "mode": 4}

    def mesh(self, name, primitives):
        self.meshes.append({"name": name, "primitives": primitives})
        return len(self.meshes) - 1

    def node(self, name, mesh=None, translation=None, rotation=None, children=None):
        n = {"name": name}
        if mesh is not None:
            n["mesh"] = mesh
        if translation is not None:
            n["translation"] = translation
        if rotation is not None:
            n["rotation"] = rotation
        if children:
            n["children"] = children
        self.nodes.append(n)
        return len(self.nodes) - 1

    def object(self, name, quads_by_material, translation=None, rotation=None):
        """A node with a mesh of one primitive per (material, quads) pair."""
        prims = [self.primitive(quads, mat) for mat, quads in quads_by_material]
        return self.node(name, self.mesh(name, prims), translation, rotation)

    def camera(self, name, eye, target, yfov_deg, aspect=1.0):
        self.cameras.append({"name": name, "type": "perspective",
                             "perspective": {"yfov": math.radians(yfov_deg), "aspectRatio": aspect,
                                             "znear": 0.01}})
        n = {"name": name, "camera": len(self.cameras) - 1, "translation": list(eye),
             "rotation": look_at_quaternion(eye, target)}
        self.nodes.append(n)
        return len(self.nodes) - 1

    def write(self, filename, description):
        while len(self.bin) % 4:
            self.bin.append(0)
        doc = {
            "asset": {"version": "2.0", "generator": "trirad scenes/make_scenes.py", "extras": {
                "description": description}},
            "scene": 0,
            "scenes": [{"name": filename.rsplit(".", 1)[0], "nodes": list(range(len(self.nodes)))}],
            "nodes": self.nodes,
            "meshes": self.meshes,
            "materials": self.materials,
            "accessors": self.accessors,
            "bufferViews": self.views,
            "buffers": [{"byteLength": len(self.bin),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(self.bin)).decode()}],
        }
        if self.cameras:
            doc["cameras"] = self.cameras
        if self.uses_strength:
            doc["extensionsUsed"] = ["KHR_materials_emissive_strength"]
        with open(os.path.join(HERE, filename), "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")


def cornell(floor_glossy=None, tall_glossy=None, walls_glossy=None, back_glossy=None, short_glossy=None,
            filename="cornell.gltf",
            description="The Cornell box: five Lambertian walls, a ceiling lamp, two white boxes."):
    """The classic Cornell box (the Cornell program's measured data, in metres, simplified to an
    axis-aligned room): open at z = 0, looked into from +Z. `floor_glossy`, `tall_glossy`,
    `back_glossy` and `short_glossy` (extras.glossy dicts) make those surfaces glossy;
    `walls_glossy` the red and green walls."""
    s = Scene()
    white = s.lambertian("white", [0.73, 0.73, 0.73])

    def glossy_or_white(name, glossy):
        return white if glossy is None else s.material(name, glossy["diffuse"], glossy=glossy)

    floor = glossy_or_white("glossy floor", floor_glossy)
    tall_white = glossy_or_white("glossy block", tall_glossy)
    back = glossy_or_white("glossy back wall", back_glossy)
    short_white = glossy_or_white("glossy short box", short_glossy)
    red = s.lambertian("red", [0.63, 0.065, 0.05])
    green = s.lambertian("green", [0.14, 0.45, 0.091])
    if walls_glossy is not None:
        red = s.material("glossy red", [0.3, 0.03, 0.02], glossy=dict(walls_glossy, diffuse=[0.3, 0.03, 0.02]))
        green = s.material("glossy green", [0.07, 0.22, 0.05], glossy=dict(walls_glossy, diffuse=[0.07, 0.22, 0.05]))
    light = s.material("light", [0.78, 0.78, 0.78], emission=[51.0, 36.0, 12.0])
    w, h, d = 5.56, 5.49, 5.59
    x0, y0 = w / 2, h / 2
    s.object("floor", [(floor, [rect([x0, 0, -d / 2], [x0, 0, 0], [0, 0, d / 2], [0, 1, 0])])])
    s.object("ceiling", [(white, [rect([x0, h, -d / 2], [x0, 0, 0], [0, 0, d / 2], [0, -1, 0])])])
    s.object("back wall", [(back, [rect([x0, y0, -d], [x0, 0, 0], [0, y0, 0], [0, 0, 1])])])
    s.object("left wall", [(red, [rect([0, y0, -d / 2], [0, y0, 0], [0, 0, d / 2], [1, 0, 0])])])
    s.object("right wall", [(green, [rect([w, y0, -d / 2], [0, y0, 0], [0, 0, d / 2], [-1, 0, 0])])])
    s.object("light", [(light, [rect([x0, h - 0.01, -2.795], [0.65, 0, 0], [0, 0, 0.525], [0, -1, 0])])])
    short = box(1.65, 1.65, 1.65)
    s.object("short box", [(short_white, list(short.values()))], translation=[3.7, 0, -1.7], rotation=yaw(-17))
    tall = box(1.65, 3.3, 1.65)
    s.object("tall box", [(tall_white, list(tall.values()))], translation=[1.85, 0, -3.5], rotation=yaw(17))
    s.camera("camera", [x0, y0, 8.0], [x0, y0, 0.0], 39.3)
    s.write(filename, description)


def glossy_suite():
    """The glossy scenes of tests/glossy.rs (not embedded): glossy rooms where glossy surfaces
    see each other, for checking against the path tracer."""
    os.makedirs(os.path.join(HERE, "glossy"), exist_ok=True)
    cornell(floor_glossy={"exponent": 300, "specular": [0.5, 0.5, 0.5], "diffuse": [0.2, 0.2, 0.2]},
            tall_glossy={"exponent": 30, "specular": [0.4, 0.4, 0.4], "diffuse": [0.3, 0.3, 0.3]},
            filename="glossy/cornell-glossy.gltf",
            description="The Cornell box with a glossy floor (alpha 300) and a glossy tall box (alpha 30).")
    cornell(walls_glossy={"exponent": 200, "specular": [0.5, 0.5, 0.5]},
            filename="glossy/facing-walls.gltf",
            description="The Cornell box with its red and green walls glossy (alpha 200), facing each other.")
    cornell(floor_glossy={"exponent": 2000, "specular": [0.6, 0.6, 0.6], "diffuse": [0.1, 0.1, 0.1]},
            filename="glossy/mirror-floor.gltf",
            description="The Cornell box with a near-mirror floor (alpha 2000).")
    cornell(floor_glossy={"exponent": 40, "specular": [0.4, 0.4, 0.4], "diffuse": [0.3, 0.3, 0.3]},
            back_glossy={"exponent": 600, "specular": [0.5, 0.5, 0.5], "diffuse": [0.2, 0.2, 0.2]},
            tall_glossy={"exponent": 10, "specular": [0.3, 0.3, 0.3], "diffuse": [0.4, 0.4, 0.4]},
            short_glossy={"exponent": 150, "specular": [0.5, 0.45, 0.4], "diffuse": [0.2, 0.2, 0.2]},
            filename="glossy/mixed-exponents.gltf",
            description="The Cornell box with four glossy surfaces of exponents 10, 40, 150 and 600.")
    grazing_block()


def wall_lamp(glossy):
    """Held out: no figure of trirad was tuned on these. A room lit by a lamp on its back wall
    (so that wall gets only indirect light), a rotated tall box and a short one; glossy: the
    right wall (alpha 40) and the tall box (alpha 150)."""
    s = Scene()
    white = s.lambertian("white", [0.65, 0.65, 0.6])
    blue = s.lambertian("blue", [0.1, 0.2, 0.6])
    if glossy:
        right = s.material("glossy wall", [0.1, 0.1, 0.1],
                           glossy={"exponent": 40, "specular": [0.4, 0.45, 0.5], "diffuse": [0.1, 0.1, 0.1]})
        tall = s.material("glossy box", [0.2, 0.1, 0.05],
                          glossy={"exponent": 150, "specular": [0.5, 0.5, 0.5], "diffuse": [0.2, 0.1, 0.05]})
    else:
        right = s.lambertian("wall", [0.5, 0.55, 0.6])
        tall = s.lambertian("box", [0.7, 0.35, 0.15])
    lamp = s.material("lamp", [0, 0, 0], emission=[12.0, 11.0, 9.0])
    h = 2.2
    closed_room(s, 1.8, h, 2.6, {"floor": white, "ceiling": white, "back": white, "front": white,
                                  "left": blue, "right": right})
    s.object("lamp", [(lamp, [rect([0.3, 1.6, -2.59], [0.3, 0, 0], [0, 0.15, 0], [0, 0, 1])])])
    s.object("tall box", [(tall, list(box(0.5, 0.9, 0.5).values()))], translation=[0.6, 0, -1.2], rotation=yaw(30))
    s.object("short box", [(white, list(box(0.6, 0.4, 0.6).values()))], translation=[-0.6, 0, -0.8],
             rotation=yaw(-15))
    s.camera("camera", [-0.9, 1.3, 2.2], [0.2, 0.6, -1.5], 55)
    name = "wall-lamp-glossy" if glossy else "wall-lamp"
    s.write(f"held-out/{name}.gltf", "Held out: a lamp on the back wall, a rotated tall box"
            + (" (glossy, alpha 150) and a glossy right wall (alpha 40)." if glossy else ", all Lambertian."))


def corridor():
    """Held out: a long corridor lit by a strip lamp at its far end's ceiling, a glossy floor
    (alpha 80) and two pillars, seen down its length."""
    s = Scene()
    wall = s.lambertian("plaster", [0.6, 0.58, 0.5])
    green = s.lambertian("green", [0.2, 0.5, 0.25])
    floor = s.material("polished floor", [0.25, 0.2, 0.15],
                       glossy={"exponent": 80, "specular": [0.35, 0.35, 0.35], "diffuse": [0.25, 0.2, 0.15]})
    lamp = s.material("strip", [0, 0, 0], emission=[8.0, 8.0, 9.0])
    h = 2.4
    closed_room(s, 1.0, h, 4.0, {"floor": floor, "ceiling": wall, "back": green, "front": wall,
                                  "left": wall, "right": wall})
    s.object("strip", [(lamp, [rect([0, h - 0.01, -3.2], [0.6, 0, 0], [0, 0, 0.1], [0, -1, 0])])])
    for i, z in enumerate([-1.5, 0.5]):
        s.object(f"pillar {i}", [(wall, list(box(0.3, h, 0.3).values()))], translation=[0.55, 0, z])
    s.camera("camera", [-0.4, 1.5, 3.6], [0.1, 0.8, -4.0], 50)
    s.write("held-out/corridor.gltf", "Held out: a corridor with a glossy floor (alpha 80), a strip lamp and two pillars.")


def uplight():
    """Held out: a tall room lit only by an up-light, a lamp facing the ceiling from a low shelf,
    so the camera sees light that has bounced at least once; a glossy table top (alpha 30) on a
    Lambertian table and a tall glossy cabinet (alpha 500) turned to the light."""
    s = Scene()
    wall = s.lambertian("warm plaster", [0.7, 0.62, 0.5])
    ceiling = s.lambertian("ceiling", [0.8, 0.8, 0.8])
    floor = s.lambertian("oak", [0.45, 0.3, 0.18])
    red = s.lambertian("red", [0.55, 0.12, 0.1])
    top = s.material("lacquer", [0.15, 0.15, 0.2],
                     glossy={"exponent": 30, "specular": [0.35, 0.35, 0.35], "diffuse": [0.15, 0.15, 0.2]})
    cabinet = s.material("chrome", [0.05, 0.05, 0.05],
                         glossy={"exponent": 500, "specular": [0.6, 0.6, 0.6], "diffuse": [0.05, 0.05, 0.05]})
    lamp = s.material("up-light", [0, 0, 0], emission=[30.0, 27.0, 22.0])
    h = 3.6
    closed_room(s, 1.5, h, 1.5, {"floor": floor, "ceiling": ceiling, "back": wall, "front": wall,
                                  "left": red, "right": wall})
    s.object("shelf", [(wall, list(box(0.8, 0.5, 0.4).values()))], translation=[-0.5, 0, -1.3])
    s.object("up-light", [(lamp, [rect([-0.5, 0.51, -1.3], [0.25, 0, 0], [0, 0, 0.12], [0, 1, 0])])])
    table = box(0.9, 0.7, 0.6)
    s.object("table", [(top, [table.pop("top")]), (wall, list(table.values()))], translation=[0.3, 0, 0.1],
             rotation=yaw(20))
    s.object("cabinet", [(cabinet, list(box(0.4, 1.9, 0.35).values()))], translation=[1.05, 0, -1.0],
             rotation=yaw(-35))
    s.camera("camera", [-1.1, 1.6, 1.3], [0.4, 1.2, -1.2], 60)
    s.write("held-out/uplight.gltf", "Held out: a tall room lit by an up-light, a glossy table top (alpha 30) "
            "and a glossy cabinet (alpha 500).")


def held_out():
    """Scenes kept out of every choice of constants: their figures are reported, never tuned on."""
    os.makedirs(os.path.join(HERE, "held-out"), exist_ok=True)
    wall_lamp(False)
    wall_lamp(True)
    corridor()
    uplight()


def closed_room(s, r, h, d, materials):
    """The six inward faces of the room |x| <= r, 0 <= y <= h, |z| <= d, each its own object,
    with `materials` by face: floor, ceiling, back (-z), front (+z), left (-x), right (+x)."""
    m = materials
    s.object("floor", [(m["floor"], [rect([0, 0, 0], [r, 0, 0], [0, 0, d], [0, 1, 0])])])
    s.object("ceiling", [(m["ceiling"], [rect([0, h, 0], [r, 0, 0], [0, 0, d], [0, -1, 0])])])
    s.object("back wall", [(m["back"], [rect([0, h / 2, -d], [r, 0, 0], [0, h / 2, 0], [0, 0, 1])])])
    s.object("front wall", [(m["front"], [rect([0, h / 2, d], [r, 0, 0], [0, h / 2, 0], [0, 0, -1])])])
    s.object("left wall", [(m["left"], [rect([-r, h / 2, 0], [0, h / 2, 0], [0, 0, d], [1, 0, 0])])])
    s.object("right wall", [(m["right"], [rect([r, h / 2, 0], [0, h / 2, 0], [0, 0, d], [-1, 0, 0])])])


def grazing_block():
    """A glossy block (alpha 60) beside a red wall, both seen at grazing from the gap between
    them: the wall's reflection in the block's face is a band that runs along the face."""
    s = Scene()
    white = s.lambertian("white", [0.7, 0.7, 0.7])
    red = s.lambertian("red wall", [0.7, 0.12, 0.08])
    green = s.lambertian("green wall", [0.15, 0.55, 0.2])
    block = s.material("glossy block", [0.15, 0.15, 0.15],
                       glossy={"exponent": 60, "specular": [0.5, 0.5, 0.5], "diffuse": [0.15, 0.15, 0.15]})
    lamp = s.material("lamp", [0.0, 0.0, 0.0], emission=[20.0, 20.0, 20.0])
    h = 2.5
    closed_room(s, 2.0, h, 3.0, {"floor": white, "ceiling": white, "back": white, "front": white,
                                  "left": red, "right": green})
    s.object("lamp", [(lamp, [rect([0, h - 0.01, -0.5], [0.35, 0, 0], [0, 0, 0.35], [0, -1, 0])])])
    b = box(0.8, 1.2, 2.8)
    s.object("block", [(block, list(b.values()))], translation=[-1.0, 0, -0.8])
    s.camera("camera", [-1.75, 1.1, 0.9], [-1.3, 0.5, -2.2], 60)
    s.write("glossy/grazing-block.gltf",
            "A glossy block (alpha 60) beside a red wall, seen at grazing from the gap between them.")


def fig9(alpha):
    """Figure 9 of the paper: a glossy square lit by a diamond-shaped lamp standing
    perpendicular to it at its far edge; the camera sees the lamp's reflection."""
    s = Scene()
    glossy = s.material(f"glossy alpha {alpha}", [0.1, 0.1, 0.1],
                        glossy={"exponent": alpha, "specular": [0.5, 0.5, 0.5], "diffuse": [0.1, 0.1, 0.1]})
    lamp = s.material("lamp", [0.0, 0.0, 0.0], emission=[3.0, 3.0, 3.0])
    s.object("reflector", [(glossy, [rect([0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0])])])
    c, r = [0, 0.8, -1.0], 0.5
    diamond = facing([add(c, [0, -r, 0]), add(c, [r, 0, 0]), add(c, [0, r, 0]), add(c, [-r, 0, 0])], [0, 0, 1])
    s.object("lamp", [(lamp, [diamond])])
    s.camera("camera", [0, 1.2, 2.6], [0, 0.1, -0.3], 45)
    s.write(f"fig9-alpha{alpha}.gltf",
            f"Figure 9: glossy square (alpha {alpha}) and a perpendicular diamond lamp.")


def fig6(kind):
    """Figure 6 of the paper: a pair of unit squares, one emitting, one glossy."""
    s = Scene()
    glossy = s.material("glossy", [0.2, 0.2, 0.2],
                        glossy={"exponent": 25, "specular": [0.5, 0.5, 0.5], "diffuse": [0.2, 0.2, 0.2]})
    emitter = s.material("emitter", [0.0, 0.0, 0.0], emission=[1.0, 1.0, 1.0])
    s.object("glossy patch", [(glossy, [rect([0.5, 0, 0.5], [0.5, 0, 0], [0, 0, 0.5], [0, 1, 0])])])
    if kind == "parallel":
        lit = rect([0.5, 1, 0.5], [0.5, 0, 0], [0, 0, 0.5], [0, -1, 0])
        eye, target = [0.5, 0.5, 3.0], [0.5, 0.5, 0.5]
    elif kind == "perpendicular":
        lit = rect([0.5, 0.5, 0], [0.5, 0, 0], [0, 0.5, 0], [0, 0, 1])
        eye, target = [0.5, 1.2, 2.5], [0.5, 0.3, 0.3]
    else:
        t = 1 / math.sqrt(2)
        lit = rect([0.5, 0.6 + 0.5 * t, -0.2 + 0.5 * t], [0.5, 0, 0], [0, 0.5 * t, 0.5 * t], [0, -t, t])
        eye, target = [0.5, 0.9, 3.0], [0.5, 0.5, 0.3]
    s.object("emitting patch", [(emitter, [lit])])
    s.camera("camera", eye, target, 45)
    s.write(f"fig6-{kind}.gltf", f"Figure 6: {kind} unit squares, one emitting, one glossy (alpha 25).")


def cube_slabs():
    """A room like the paper's Figure 12: coloured Lambertian walls, a ceiling lamp, a cube with
    a glossy top and three thin slabs with glossy broad faces."""
    s = Scene()
    floor = s.lambertian("floor", [0.55, 0.55, 0.5])
    ceiling = s.lambertian("ceiling", [0.75, 0.75, 0.75])
    back = s.lambertian("back wall", [0.35, 0.45, 0.7])
    left = s.lambertian("left wall", [0.7, 0.25, 0.2])
    right = s.lambertian("right wall", [0.25, 0.6, 0.3])
    front = s.lambertian("front wall", [0.7, 0.65, 0.3])
    side = s.lambertian("cube sides", [0.6, 0.6, 0.6])
    top = s.material("cube top", [0.05, 0.05, 0.05],
                     glossy={"exponent": 500, "specular": [0.6, 0.6, 0.6], "diffuse": [0.05, 0.05, 0.05]})
    slab500 = s.material("slab alpha 500", [0.1, 0.1, 0.1],
                         glossy={"exponent": 500, "specular": [0.6, 0.55, 0.5], "diffuse": [0.1, 0.1, 0.1]})
    slab100 = s.material("slab alpha 100", [0.1, 0.1, 0.1],
                         glossy={"exponent": 100, "specular": [0.5, 0.55, 0.6], "diffuse": [0.1, 0.1, 0.1]})
    edge = s.lambertian("slab edges", [0.5, 0.5, 0.5])
    lamp = s.material("lamp", [0.0, 0.0, 0.0], emission=[25.0, 25.0, 25.0])
    h = 3.5
    closed_room(s, 3.0, h, 3.0, {"floor": floor, "ceiling": ceiling, "back": back, "front": front,
                                  "left": left, "right": right})
    s.object("lamp", [(lamp, [rect([0, h - 0.01, 0], [0.6, 0, 0], [0, 0, 0.6], [0, -1, 0])])])
    cube = box(1.0, 1.0, 1.0)
    s.object("cube", [(top, [cube["top"]]), (side, [cube[k] for k in ("+x", "-x", "+z", "-z")])],
             rotation=yaw(30))
    # Thin slabs standing on edge; their broad faces are the +z and -z ones.
    for name, mat, pos, angle in [("slab 1", slab500, [-1.7, 0, -0.6], 70), ("slab 2", slab100, [0.2, 0, -1.9], 5),
                                  ("slab 3", slab500, [1.7, 0, -0.3], -60)]:
        slab = box(1.6, 1.1, 0.08)
        s.object(name, [(mat, [slab["+z"], slab["-z"]]), (edge, [slab[k] for k in ("top", "+x", "-x")])],
                 translation=pos, rotation=yaw(angle))
    s.camera("camera", [0.3, 1.9, 2.8], [0, 0.6, -0.5], 60)
    s.write("cube-slabs.gltf", "Figure 12: a room with a glossy-topped cube and three glossy slabs.")


if __name__ == "__main__":
    cornell()
    for a in (25, 100, 500):
        fig9(a)
    for k in ("parallel", "perpendicular", "oriented"):
        fig6(k)
    cube_slabs()
    glossy_suite()
    held_out()
