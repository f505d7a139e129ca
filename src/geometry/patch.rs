//! Quadtree patches (section 3): an input quad splits bilinearly into four, a triangle into four
//! by its edge midpoints. A patch is named by a [`PatchKey`] (input polygon plus quadtree path),
//! so its geometry is a pure function of its name and refinements running in parallel agree on
//! every patch without sharing state.

use glam::{Vec2, Vec3};

use crate::scene::Polygon;

/// The deepest quadtree level a key can name (2 bits a level in a `u64`).
pub const MAX_DEPTH: u8 = 31;

/// The name of a patch: its input polygon and its path down the quadtree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PatchKey {
    /// Index of the input polygon.
    pub input: u32,
    /// Level in the quadtree (0: the input polygon itself).
    pub depth: u8,
    /// Child indices, two bits a level, level 1 in the lowest bits.
    pub path: u64,
}

impl PatchKey {
    /// The key as two words for seeding a hash (depth folded into the path's unused top bits),
    /// so every patch's jitter is its own and reproducible.
    pub fn words(self) -> [u64; 2] {
        [u64::from(self.input), self.path ^ (u64::from(self.depth) << 58)]
    }

    /// The root patch of input polygon `input`.
    pub fn root(input: u32) -> PatchKey {
        PatchKey { input, depth: 0, path: 0 }
    }

    /// Child `c` (0..4).
    pub fn child(self, c: u8) -> PatchKey {
        PatchKey {
            input: self.input,
            depth: self.depth + 1,
            path: self.path | (u64::from(c) << (2 * self.depth)),
        }
    }

    /// The parent, `None` for a root.
    pub fn parent(self) -> Option<PatchKey> {
        if self.depth == 0 {
            return None;
        }
        let d = self.depth - 1;
        Some(PatchKey { input: self.input, depth: d, path: self.path & ((1u64 << (2 * d)) - 1) })
    }

    /// The child index taken at level `level` (1-based) of the path.
    pub fn child_at(self, level: u8) -> u8 {
        ((self.path >> (2 * (level - 1))) & 3) as u8
    }

    /// The ancestor at `depth` (itself when `depth == self.depth`).
    pub fn ancestor(self, depth: u8) -> PatchKey {
        let mask = if depth == 0 { 0 } else { (1u64 << (2 * depth)) - 1 };
        PatchKey { input: self.input, depth, path: self.path & mask }
    }

    /// True when `self` is `other` or one of its ancestors.
    pub fn contains(self, other: PatchKey) -> bool {
        self.input == other.input && self.depth <= other.depth && other.ancestor(self.depth) == self
    }
}

/// The geometry of one patch.
#[derive(Clone, Copy, Debug)]
pub struct PatchGeom {
    /// Its name.
    pub key: PatchKey,
    /// Corners (4 for a quad; for a triangle the fourth repeats the first).
    pub corners: [Vec3; 4],
    /// True for a triangle.
    pub triangle: bool,
    /// Unit front normal (that of the input polygon: patches are planar).
    pub normal: Vec3,
    /// Area.
    pub area: f32,
    /// Centre of the bounding sphere (the corners' centroid).
    pub center: Vec3,
    /// Radius of the bounding sphere.
    pub radius: f32,
}

impl PatchGeom {
    /// The root patch of an input polygon.
    pub fn root(input: u32, poly: &Polygon) -> PatchGeom {
        PatchGeom::from_corners(PatchKey::root(input), poly.vertices, poly.is_triangle(), poly.normal)
    }

    fn from_corners(key: PatchKey, corners: [Vec3; 4], triangle: bool, normal: Vec3) -> PatchGeom {
        let n = if triangle { 3 } else { 4 };
        let center = corners[..n].iter().copied().sum::<Vec3>() / n as f32;
        let radius = corners[..n].iter().map(|c| (*c - center).length()).fold(0.0, f32::max);
        let mut cross = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        if !triangle {
            cross += (corners[2] - corners[0]).cross(corners[3] - corners[0]);
        }
        let mut c = corners;
        if triangle {
            c[3] = c[0];
        }
        PatchGeom { key, corners: c, triangle, normal, area: 0.5 * cross.length(), center, radius }
    }

    /// Its real corners: three for a triangle, four for a quad.
    pub fn vertices(&self) -> &[Vec3] {
        &self.corners[..if self.triangle { 3 } else { 4 }]
    }

    /// The geometry of the patch named `key` under input polygon `poly`.
    pub fn of_key(key: PatchKey, poly: &Polygon) -> PatchGeom {
        let mut g = PatchGeom::root(key.input, poly);
        for level in 1..=key.depth {
            g = g.child(key.child_at(level));
        }
        g
    }

    /// Child `c` (0..4) of the quadtree split.
    pub fn child(&self, c: u8) -> PatchGeom {
        let [a, b, cc, d] = self.corners;
        let key = self.key.child(c);
        let corners = if self.triangle {
            let (ab, bc, ca) = ((a + b) * 0.5, (b + cc) * 0.5, (cc + a) * 0.5);
            match c {
                0 => [a, ab, ca, a],
                1 => [ab, b, bc, ab],
                2 => [ca, bc, cc, ca],
                _ => [bc, ca, ab, bc],
            }
        } else {
            let (ab, bc, cd, da) = ((a + b) * 0.5, (b + cc) * 0.5, (cc + d) * 0.5, (d + a) * 0.5);
            let m = (a + b + cc + d) * 0.25;
            match c {
                0 => [a, ab, m, da],
                1 => [ab, b, bc, m],
                2 => [m, bc, cc, cd],
                _ => [da, m, cd, d],
            }
        };
        PatchGeom::from_corners(key, corners, self.triangle, self.normal)
    }

    /// All four children.
    pub fn children(&self) -> [PatchGeom; 4] {
        [self.child(0), self.child(1), self.child(2), self.child(3)]
    }

    /// The point at parameter `uv` in [0,1]^2: bilinear on a quad; on a triangle the square is
    /// folded onto it, so uniform `uv` gives uniform points.
    pub fn point(&self, uv: Vec2) -> Vec3 {
        let [a, b, c, d] = self.corners;
        if self.triangle {
            let (mut u, mut v) = (uv.x, uv.y);
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            a + (b - a) * u + (c - a) * v
        } else {
            let bottom = a.lerp(b, uv.x);
            let top = d.lerp(c, uv.x);
            bottom.lerp(top, uv.y)
        }
    }
}

/// Which child of a patch holds the point of local coordinates `uv`, and its coordinates in the
/// child. Quads use bilinear `(u, v)`; triangles barycentric `(u, v)` along `b - a` and `c - a`.
pub fn locate_child(triangle: bool, uv: Vec2) -> (u8, Vec2) {
    let (u, v) = (uv.x, uv.y);
    if triangle {
        if u >= 0.5 {
            (1, Vec2::new(2.0 * u - 1.0, 2.0 * v))
        } else if v >= 0.5 {
            (2, Vec2::new(2.0 * u, 2.0 * v - 1.0))
        } else if u + v < 0.5 {
            (0, Vec2::new(2.0 * u, 2.0 * v))
        } else {
            (3, Vec2::new(1.0 - 2.0 * u, 1.0 - 2.0 * v))
        }
    } else {
        match (u >= 0.5, v >= 0.5) {
            (false, false) => (0, Vec2::new(2.0 * u, 2.0 * v)),
            (true, false) => (1, Vec2::new(2.0 * u - 1.0, 2.0 * v)),
            (true, true) => (2, Vec2::new(2.0 * u - 1.0, 2.0 * v - 1.0)),
            (false, true) => (3, Vec2::new(2.0 * u, 2.0 * v - 1.0)),
        }
    }
}

/// Local coordinates of point `p` (on the polygon's plane) in an input polygon: barycentric for
/// a triangle, the inverse of the bilinear map for a quad (Newton's method; planar convex quads
/// converge in a few steps). Clamped to the unit square.
pub fn polygon_uv(poly: &Polygon, p: Vec3) -> Vec2 {
    let [a, b, c, d] = poly.vertices;
    let n = poly.normal;
    // Work in the polygon's plane: 2D coordinates along two in-plane axes.
    let e1 = (b - a).normalize_or(Vec3::X);
    let e2 = n.cross(e1);
    let to2 = |q: Vec3| Vec2::new((q - a).dot(e1), (q - a).dot(e2));
    let (pb, pc, pd, pp) = (to2(b), to2(c), to2(d), to2(p));
    let uv = if poly.is_triangle() {
        let det = pb.x * pc.y - pb.y * pc.x;
        if det.abs() < f32::MIN_POSITIVE {
            Vec2::ZERO
        } else {
            Vec2::new((pp.x * pc.y - pp.y * pc.x) / det, (pb.x * pp.y - pb.y * pp.x) / det)
        }
    } else {
        let mut uv = Vec2::splat(0.5);
        for _ in 0..8 {
            let (u, v) = (uv.x, uv.y);
            let q = pb * (u * (1.0 - v)) + pc * (u * v) + pd * ((1.0 - u) * v);
            let du = pb * (1.0 - v) + pc * v - pd * v;
            let dv = -pb * u + pc * u + pd * (1.0 - u);
            let r = q - pp;
            let det = du.x * dv.y - du.y * dv.x;
            if det.abs() < f32::MIN_POSITIVE {
                break;
            }
            let step = Vec2::new((r.x * dv.y - r.y * dv.x) / det, (du.x * r.y - du.y * r.x) / det);
            uv -= step;
            if step.length_squared() < 1e-14 {
                break;
            }
        }
        uv
    };
    uv.clamp(Vec2::ZERO, Vec2::ONE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rgb::Rgb;
    use crate::scene::MaterialId;

    fn quad() -> Polygon {
        let c = [Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0), Vec3::new(2.5, 1.0, 0.0), Vec3::new(0.0, 1.5, 0.0)];
        Polygon::new(&c, MaterialId(0), Rgb::BLACK, String::new()).unwrap()
    }

    #[test]
    fn children_tile_the_parent() {
        let p = quad();
        let g = PatchGeom::root(0, &p);
        let sum: f32 = g.children().iter().map(|c| c.area).sum();
        assert!((sum - g.area).abs() < 1e-5 * g.area);
        let t = Polygon::new(&p.vertices[..3], MaterialId(0), Rgb::BLACK, String::new()).unwrap();
        let gt = PatchGeom::root(0, &t);
        for c in gt.children() {
            assert!((c.area - gt.area / 4.0).abs() < 1e-6);
        }
    }

    #[test]
    fn keys_name_their_geometry() {
        let p = quad();
        let k = PatchKey::root(0).child(2).child(1).child(3);
        let g = PatchGeom::of_key(k, &p);
        assert_eq!(g.key, k);
        assert_eq!(k.parent().unwrap().parent().unwrap(), PatchKey::root(0).child(2));
        assert!(PatchKey::root(0).child(2).contains(k));
        assert!(!PatchKey::root(0).child(1).contains(k));
    }

    #[test]
    fn locating_a_point_finds_the_child_that_holds_it() {
        for p in
            [quad(), Polygon::new(&quad().vertices[..3], MaterialId(0), Rgb::BLACK, String::new()).unwrap()]
        {
            let root = PatchGeom::root(0, &p);
            for (i, uv) in [(0.1, 0.2), (0.7, 0.1), (0.2, 0.6), (0.3, 0.3), (0.9, 0.8)].iter().enumerate() {
                let uv = Vec2::new(uv.0, uv.1);
                let x = root.point(uv);
                let found = polygon_uv(&p, x);
                assert!((root.point(found) - x).length() < 1e-4, "case {i}: {found} for {uv}");
                let (c, local) = locate_child(p.is_triangle(), found);
                let child = root.child(c);
                assert!((child.point(local) - x).length() < 1e-4, "case {i}");
            }
        }
    }
}
