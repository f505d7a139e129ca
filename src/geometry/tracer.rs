//! Ray casting against the input polygons through a compressed wide BVH (`obvhs`).

use std::time::Duration;

use glam::{Vec2, Vec3, Vec3A};
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;

use crate::scene::texture::BaseTexture;
use crate::scene::Scene;

/// The nearest surface a ray meets.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Index of the input polygon.
    pub polygon: u32,
    /// Distance along the (unit) ray direction.
    pub t: f32,
    /// The hit point.
    pub point: Vec3,
    /// True when the ray met the polygon's front face.
    pub front: bool,
}

/// A triangle's texture coordinates and the texture whose holes it has.
struct Mask {
    uv: [Vec2; 3],
    texture: BaseTexture,
}

/// No mask.
const UNMASKED: u32 = u32::MAX;

/// Visibility and nearest-hit queries over a scene's polygons.
pub struct Tracer {
    bvh: CwBvh,
    /// Triangles in BVH primitive order.
    triangles: Vec<Triangle>,
    /// Input polygon of each triangle, in BVH primitive order.
    owner: Vec<u32>,
    normals: Vec<Vec3>,
    /// Per triangle (BVH order): its polygon has a twin back to back, so a ray that meets its
    /// back passes through (the twin's front, at the same place, is what it meets).
    twinned: Vec<bool>,
    /// Per triangle (BVH order): its cut-out mask (`alphaMode: MASK`), an index into `masks`.
    mask_of: Vec<u32>,
    masks: Vec<Mask>,
    /// Some triangle is twinned or masked (else every test is the plain one).
    special: bool,
    /// Offset that keeps a ray from meeting the surface it leaves: a small fraction of the
    /// scene's size, so it scales with the scene.
    epsilon: f32,
}

impl Tracer {
    /// Build the BVH over every polygon of `scene` (quads as two triangles).
    pub fn new(scene: &Scene) -> Tracer {
        let mut tris = Vec::with_capacity(scene.polygons.len() * 2);
        let mut owner = Vec::with_capacity(scene.polygons.len() * 2);
        let mut masks = Vec::new();
        let mut mask_of = Vec::with_capacity(scene.polygons.len() * 2);
        for (i, p) in scene.polygons.iter().enumerate() {
            let v: Vec<Vec3A> = p.corners().iter().map(|c| Vec3A::from(*c)).collect();
            let cut = scene.material_of(p).base_texture.as_ref().filter(|t| t.cutoff.is_some());
            let mut push = |tri: Triangle, uv: [Vec2; 3]| {
                tris.push(tri);
                owner.push(i as u32);
                mask_of.push(match cut {
                    Some(t) => {
                        masks.push(Mask { uv, texture: t.clone() });
                        (masks.len() - 1) as u32
                    }
                    None => UNMASKED,
                });
            };
            let t = p.texcoords;
            push(Triangle { v0: v[0], v1: v[1], v2: v[2] }, [t[0], t[1], t[2]]);
            if v.len() == 4 {
                push(Triangle { v0: v[0], v1: v[2], v2: v[3] }, [t[0], t[2], t[3]]);
            }
        }
        let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Duration::default());
        let triangles: Vec<Triangle> = bvh.primitive_indices.iter().map(|&i| tris[i as usize]).collect();
        let owner: Vec<u32> = bvh.primitive_indices.iter().map(|&i| owner[i as usize]).collect();
        let mask_of: Vec<u32> = bvh.primitive_indices.iter().map(|&i| mask_of[i as usize]).collect();
        let normals = scene.polygons.iter().map(|p| p.normal).collect();
        let twinned: Vec<bool> = owner.iter().map(|&p| scene.polygons[p as usize].twinned).collect();
        let special = !masks.is_empty() || twinned.iter().any(|&t| t);
        Tracer {
            bvh,
            triangles,
            owner,
            normals,
            twinned,
            mask_of,
            masks,
            special,
            epsilon: 1e-5 * scene.scale(),
        }
    }

    /// Distance along `r` to triangle `id` (infinite for a miss, and for the back of a twin).
    #[inline]
    fn hit_distance(&self, r: &Ray, id: usize) -> f32 {
        if !self.special {
            return self.triangles[id].intersect(r);
        }
        if self.twinned[id] && self.normals[self.owner[id] as usize].dot(Vec3::from(r.direction)) > 0.0 {
            return f32::INFINITY;
        }
        let t = self.triangles[id].intersect(r);
        let m = self.mask_of[id];
        if m == UNMASKED || !t.is_finite() {
            return t;
        }
        // A hole of a cut-out texture: the ray goes on.
        let tri = &self.triangles[id];
        let p = r.origin + r.direction * t;
        let (e1, e2, d) = (tri.v1 - tri.v0, tri.v2 - tri.v0, p - tri.v0);
        let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let (d1, d2) = (d.dot(e1), d.dot(e2));
        let det = d11 * d22 - d12 * d12;
        if det.abs() < f32::MIN_POSITIVE {
            return t;
        }
        let (b1, b2) = ((d22 * d1 - d12 * d2) / det, (d11 * d2 - d12 * d1) / det);
        let mask = &self.masks[m as usize];
        let uv = mask.uv[0] + (mask.uv[1] - mask.uv[0]) * b1 + (mask.uv[2] - mask.uv[0]) * b2;
        if mask.texture.masked(uv) {
            f32::INFINITY
        } else {
            t
        }
    }

    /// The ray offset used to leave a surface, in scene units.
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// The nearest hit along `dir` (unit) from `origin`, beyond `tmin`.
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tmin: f32) -> Option<Hit> {
        self.intersect_between(origin, dir, tmin, f32::INFINITY)
    }

    /// The nearest hit along `dir` (unit) from `origin` between `tmin` and `tmax`.
    pub fn intersect_between(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<Hit> {
        if self.triangles.is_empty() || tmax.partial_cmp(&tmin) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let ray = Ray::new(origin.into(), dir.into(), tmin, tmax);
        let mut hit = RayHit::none();
        if self.bvh.ray_traverse(ray, &mut hit, |r, id| self.hit_distance(r, id)) {
            let polygon = self.owner[hit.primitive_id as usize];
            let front = self.normals[polygon as usize].dot(dir) < 0.0;
            Some(Hit { polygon, t: hit.t, point: origin + dir * hit.t, front })
        } else {
            None
        }
    }

    /// True when the ray from `origin` along `dir` (unit) meets no polygon past the surface
    /// offset: it leaves the scene.
    pub fn escapes(&self, origin: Vec3, dir: Vec3) -> bool {
        if self.triangles.is_empty() {
            return true;
        }
        let ray = Ray::new(origin.into(), dir.into(), self.epsilon, f32::INFINITY);
        self.bvh.ray_traverse_miss(ray, |r, id| self.hit_distance(r, id))
    }

    /// True when the open segment from `a` to `b` meets no polygon. Both ends are pulled in by
    /// the surface offset so the surfaces they lie on do not count.
    pub fn visible(&self, a: Vec3, b: Vec3) -> bool {
        let d = b - a;
        let len = d.length();
        if len.is_nan() || len <= 2.0 * self.epsilon || self.triangles.is_empty() {
            return true;
        }
        let dir = d / len;
        let ray = Ray::new(a.into(), dir.into(), self.epsilon, len - self.epsilon);
        self.bvh.ray_traverse_miss(ray, |r, id| self.hit_distance(r, id))
    }
}
