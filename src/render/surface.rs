//! What an eye ray meets: the surface point a pixel sample shades (its polygon, parameters,
//! point and normals) and the element of the hierarchy under it. Every part of a pixel's
//! shading starts from one.

use glam::{Vec2, Vec3};

use crate::geometry::patch::{locate_child, polygon_uv};
use crate::geometry::Tracer;
use crate::scene::Scene;
use crate::solver::Hierarchy;

/// What shading a pixel sample reads: the scene, its tracer and the solved hierarchy. The
/// parts of a pixel's radiance (its lights, the final gather, the glossy reflection, an element
/// at a point) each take it whole.
#[derive(Clone, Copy)]
pub(super) struct Shading<'a> {
    pub(super) scene: &'a Scene,
    pub(super) tracer: &'a Tracer,
    pub(super) h: &'a Hierarchy,
}

/// What a pixel sample needs to know about the surface it sees.
pub(super) struct SurfacePoint {
    pub(super) input: u32,
    pub(super) uv: Vec2,
    pub(super) point: Vec3,
    pub(super) normal: Vec3,
    /// The shading normal there (the geometric one without `NORMAL`s).
    pub(super) shading: Vec3,
}

/// The front face a ray from `origin` along `dir` meets: none for a back face or a miss.
pub(super) fn surface_point(scene: &Scene, tracer: &Tracer, origin: Vec3, dir: Vec3) -> Option<SurfacePoint> {
    trace_eye_ray(scene, tracer, origin, dir).0
}

/// The front face a ray from `origin` along `dir` meets (none for a back face or a miss), and
/// whether it left the scene.
pub(super) fn trace_eye_ray(
    scene: &Scene,
    tracer: &Tracer,
    origin: Vec3,
    dir: Vec3,
) -> (Option<SurfacePoint>, bool) {
    match tracer.intersect(origin, dir, 0.0) {
        None => (None, true),
        Some(hit) if !hit.front => (None, false),
        Some(hit) => (Some(front_point(scene, &hit)), false),
    }
}

/// The surface point of a front-face hit.
pub(super) fn front_point(scene: &Scene, hit: &crate::geometry::Hit) -> SurfacePoint {
    let poly = &scene.polygons[hit.polygon as usize];
    let uv = polygon_uv(poly, hit.point);
    SurfacePoint {
        input: hit.polygon,
        uv,
        point: hit.point,
        normal: poly.normal,
        shading: poly.shading_normal(uv),
    }
}

/// The element of the hierarchy under surface point `sp`.
pub(super) fn element_at(scene: &Scene, h: &Hierarchy, sp: &SurfacePoint) -> u32 {
    let mut p = h.roots[sp.input as usize];
    let mut uv = sp.uv;
    let tri = scene.polygons[sp.input as usize].is_triangle();
    while !h.patches[p as usize].is_leaf() {
        let (c, local) = locate_child(tri, uv);
        p = h.patches[p as usize].children[c as usize];
        uv = local;
    }
    p
}
