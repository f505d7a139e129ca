//! View importance (Smits, Arvo and Salesin 1992, within the paper's refinement): how much an
//! error in the radiance leaving a patch can show in the image of one camera. Refinement
//! multiplies a link's or a triple's error by its receiver's importance, so what the camera
//! cannot see stays coarse.
//!
//! The importance of a patch is the largest throughput of an eye path that meets it: 1 where the
//! eye sees it directly, weighted by the sampled lobe through glossy reflectors (what a mirror
//! shows counts as seen), and one diffuse bounce further `ρd F`, `F` the form factor from the
//! point the eye saw to the patch (estimated by that point's bounce rays). It is an estimate of
//! how much of an error in the patch's radiance one pixel can show, in `[0, 1]`, and it does not
//! depend on the image's size. Paths are traced from the camera before any refinement, so both passes use it; a patch
//! no path meets (behind the camera, seen only after two diffuse bounces) has importance 0, and
//! its links are accepted as soon as they are made. Where the paths are too sparse to tell a
//! patch from its parent (fewer than [`SURE_HITS`] expected in it) it inherits the parent's.

use std::collections::HashMap;

use glam::{Vec2, Vec3};

use crate::brdf::HalfVectorLobe;
use crate::geometry::light_query::cosine_direction;
use crate::geometry::patch::{locate_child, polygon_uv};
use crate::geometry::{PatchKey, Tracer};
use crate::sampling::{hash_words, Rng};
use crate::scene::{Camera, Scene};

/// Eye rays a side, jittered over the image plane: about one a pixel of a 128x128 image.
pub const EYE_SIDE: u32 = 128;

/// Diffuse bounce rays a side from each point an eye path meets.
const BOUNCE_SIDE: u32 = 2;

/// Glossy reflections followed from a glossy point, each one deeper at most this many times.
const GLOSSY_DEPTH: u32 = 3;

/// Quadtree levels below each input polygon at which hits are counted.
const DEPTH: u8 = 10;

/// Hits a patch would hold, from its parent's count, for none in it to mean that the paths miss
/// it rather than that they are too few.
const SURE_HITS: f32 = 2.0;

/// The importance of every patch for one camera (see the module's docs).
#[derive(Debug, Default)]
pub struct ViewImportance {
    /// Per patch with a hit (every ancestor of a hit down to [`DEPTH`]): the largest throughput
    /// of a path that met it, and the number of hits.
    hits: HashMap<PatchKey, (f32, u32)>,
}

impl ViewImportance {
    /// Trace the eye paths of `camera`, for an image of width over height `aspect`, through
    /// `scene` (seeded by `seed`).
    pub fn trace(
        scene: &Scene,
        tracer: &Tracer,
        (camera, aspect): (&Camera, f32),
        seed: u64,
    ) -> ViewImportance {
        let mut out = ViewImportance::default();
        let mut rng = Rng::new(hash_words(&[seed, crate::sampling::salt::IMPORTANCE]));
        for s in 0..EYE_SIDE * EYE_SIDE {
            let sx = ((s % EYE_SIDE) as f32 + rng.next_f32()) / EYE_SIDE as f32;
            let sy = ((s / EYE_SIDE) as f32 + rng.next_f32()) / EYE_SIDE as f32;
            let dir = camera.ray_direction(sx, sy, aspect);
            out.follow((scene, tracer), (camera.position, dir), (1.0, GLOSSY_DEPTH), &mut rng);
        }
        out
    }

    /// Follow the ray `(from, dir)` carrying `weight`: record what it meets, reflect on through
    /// glossy reflectors (`glossy_left` more times) and bounce once diffusely.
    fn follow(
        &mut self,
        (scene, tracer): (&Scene, &Tracer),
        (from, dir): (Vec3, Vec3),
        (weight, glossy_left): (f32, u32),
        rng: &mut Rng,
    ) {
        let eps = tracer.epsilon();
        let Some(hit) = tracer.intersect(from, dir, 0.0) else { return };
        if !hit.front {
            return;
        }
        for key in keys(scene, hit.polygon, hit.point) {
            self.merge(key, weight, 1);
        }
        let poly = &scene.polygons[hit.polygon as usize];
        let m = scene.material_of(poly);
        let n = poly.normal;
        let x = hit.point + n * eps;
        let rho_d = scene.diffuse_of(poly).max_channel();
        if rho_d > 0.0 {
            // Each ray stands for its share of the point's form factors: summed over the rays
            // that meet a patch, `ρd F` from this point to it.
            let rays = BOUNCE_SIDE * BOUNCE_SIDE;
            let mut met: HashMap<PatchKey, (f32, u32)> = HashMap::new();
            for b in 0..rays {
                let d = cosine_direction(n, (b % BOUNCE_SIDE, b / BOUNCE_SIDE), BOUNCE_SIDE, rng);
                if let Some(h) = tracer.intersect(x, d, 0.0).filter(|h| h.front) {
                    for key in keys(scene, h.polygon, h.point) {
                        let e = met.entry(key).or_insert((0.0, 0));
                        e.0 += weight * rho_d / rays as f32;
                        e.1 += 1;
                    }
                }
            }
            for (key, (w, n)) in met {
                self.merge(key, w.min(1.0), n);
            }
        }
        let rho_s = m.specular.max_channel();
        if rho_s > 0.0 && glossy_left > 0 {
            let t = n.any_orthonormal_pair();
            let lobe = HalfVectorLobe::new(n, t, m.exponent);
            let u = Vec2::new(rng.next_f32(), rng.next_f32());
            if let Some((wo, f, pdf)) = lobe.reflect_with_lobe(-dir, u, m.theta_bound.cos()) {
                let w = weight * (rho_s * f * n.dot(wo).max(0.0) / pdf.max(f32::MIN_POSITIVE)).min(1.0);
                if w > 0.0 {
                    self.follow((scene, tracer), (x, wo), (w, glossy_left - 1), rng);
                }
            }
        }
    }

    /// `count` hits on patch `key` by paths of throughput up to `weight`.
    fn merge(&mut self, key: PatchKey, weight: f32, count: u32) {
        let e = self.hits.entry(key).or_insert((0.0, 0));
        e.0 = e.0.max(weight);
        e.1 += count;
    }

    /// The importance of patch `key`, in `[0, 1]`; a patch finer than [`DEPTH`] has its
    /// ancestor's at that depth.
    pub fn weight(&self, key: PatchKey) -> f32 {
        let mut k = key.ancestor(key.depth.min(DEPTH));
        let mut up = 0i32;
        loop {
            if let Some(&(w, n)) = self.hits.get(&k) {
                let expected = n as f32 / 4f32.powi(up);
                return if up == 0 || expected < SURE_HITS { w } else { 0.0 };
            }
            match k.parent() {
                Some(p) => {
                    k = p;
                    up += 1;
                }
                None => return 0.0,
            }
        }
    }
}

/// The patches of polygon `input` down to [`DEPTH`] that hold `point`.
fn keys(scene: &Scene, input: u32, point: Vec3) -> impl Iterator<Item = PatchKey> {
    let poly = &scene.polygons[input as usize];
    let tri = poly.is_triangle();
    let mut uv = polygon_uv(poly, point);
    let mut key = PatchKey::root(input);
    (0..=DEPTH).map(move |depth| {
        let here = key;
        if depth < DEPTH {
            let (c, local) = locate_child(tri, uv);
            key = key.child(c);
            uv = local;
        }
        here
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rgb::Rgb;
    use crate::scene::{Material, MaterialId, Polygon};

    /// A closed box 4 wide about the origin (faces inward, ρd 0.5), a lamp patch under its
    /// ceiling, and a quad outside it that nothing inside can reach; the camera at the centre
    /// looks toward -z with a narrow field.
    fn room() -> Scene {
        let v = Vec3::new;
        let quad = |c: [Vec3; 4], e: f32| Polygon::new(&c, MaterialId(0), Rgb::splat(e), String::new());
        let faces = crate::scene::box_corners(Vec3::splat(-2.0), Vec3::splat(2.0));
        let mut polygons: Vec<Polygon> = faces.iter().filter_map(|c| quad(*c, 0.0)).collect();
        polygons
            .extend(quad([v(-0.3, 1.9, -0.3), v(0.3, 1.9, -0.3), v(0.3, 1.9, 0.3), v(-0.3, 1.9, 0.3)], 1.0));
        polygons.extend(quad([v(5.0, 0.0, 0.0), v(5.0, 0.0, 1.0), v(5.0, 1.0, 1.0), v(5.0, 1.0, 0.0)], 0.0));
        let m = Material::lambertian("walls", Rgb::splat(0.5));
        Scene::new(polygons, vec![m], Camera::look_at(Vec3::ZERO, -Vec3::Z, Vec3::Y, 0.6))
    }

    #[test]
    fn what_the_camera_sees_counts_whole_what_it_reaches_by_a_bounce_less_and_the_rest_nothing() {
        let scene = room();
        let tracer = Tracer::new(&scene);
        let imp = ViewImportance::trace(&scene, &tracer, (&scene.camera, 1.0), 7);
        // The back wall (z = -2, polygon 2) in the middle of the view, four levels down.
        let at = |p: Vec3, depth: usize| keys(&scene, 2, p).nth(depth).unwrap_or(PatchKey::root(2));
        assert_eq!(imp.weight(PatchKey::root(2)), 1.0);
        assert_eq!(imp.weight(at(Vec3::new(0.1, 0.1, -2.0), 4)), 1.0);
        // Its corner, outside the field of view, is met by bounces only.
        let corner = imp.weight(at(Vec3::new(1.9, -1.9, -2.0), 3));
        assert!(corner < 0.5, "the back wall's corner: {corner}");
        // The wall behind the camera (z = 2, polygon 3): met only by bounces off the back wall.
        let behind = imp.weight(PatchKey::root(3));
        assert!(behind > 0.0 && behind < 0.5, "behind the camera: {behind}");
        // The quad outside the room: no path reaches it.
        assert_eq!(imp.weight(PatchKey::root(7)), 0.0);
        for key in imp.hits.keys() {
            let w = imp.weight(*key);
            assert!((0.0..=1.0).contains(&w), "{key:?}: {w}");
        }
        // The same seed traces the same paths.
        let again = ViewImportance::trace(&scene, &tracer, (&scene.camera, 1.0), 7);
        assert_eq!(again.hits.len(), imp.hits.len());
        assert!(imp.hits.iter().all(|(k, w)| again.hits.get(k) == Some(w)));
    }
}
