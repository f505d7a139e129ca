//! Emitting polygons as lights: the direct light of an emitter on a Lambertian surface is
//! sampled, not linked (the final gather of Lischinski, Smits and Greenberg 1994 and
//! Christensen 1995, section 7.9, for the first bounce). Each element keeps the mean irradiance
//! each sampled emitter gives it (for what it reflects onward), and each pixel sample evaluates
//! the emitter again at its own point: the exact point-to-polygon form factor times shadow rays
//! stratified over the emitter, as a path tracer's next-event estimation does. Shadows then
//! fall where the lamp puts them, not where the element mesh does, and refinement spends no
//! links on the light that varies most across a surface.
//!
//! What a sampled emitter sends through the links is its reflected radiance alone; its glossy
//! reflection (triples through glossy reflectors, toward patches and toward the eye) still
//! carries its emission, as the lobe needs the hierarchy there.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use crate::geometry::form_factor::form_factor_point_patch;
use crate::geometry::{PatchGeom, Tracer};
use crate::sampling::Rng;
use crate::scene::Scene;

/// Most emitting polygons that are sampled; the brightest (by emitted power) are, the rest are
/// linked as any other source. Each costs a shadow ray per pixel sample and per element point.
pub const MAX_SAMPLED: usize = 16;

/// The emitting polygons whose direct light is sampled, in index order: untextured emitters
/// (a point form factor needs a uniform emitter), at most [`MAX_SAMPLED`], the brightest first.
pub fn sampled_emitters(scene: &Scene) -> Vec<u32> {
    let mut candidates: Vec<(f32, u32)> = scene
        .polygons
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.emission.is_black() && scene.material_of(p).emissive_texture.is_none())
        .map(|(i, p)| (p.emission.max_channel() * p.area, i as u32))
        .collect();
    // Brightest first, ties by index: the choice is a function of the scene alone.
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    candidates.truncate(MAX_SAMPLED);
    let mut out: Vec<u32> = candidates.into_iter().map(|(_, i)| i).collect();
    out.sort_unstable();
    out
}

/// True when some of emitter `e`'s front can light the front of `r`: each has a corner strictly
/// in front of the other's plane.
pub fn faces(r: &PatchGeom, e: &PatchGeom, eps: f32) -> bool {
    let ahead = |p: &PatchGeom, q: &PatchGeom| p.vertices().iter().any(|c| q.normal.dot(*c - q.center) > eps);
    ahead(r, e) && ahead(e, r)
}

/// Points of an emitter a shadow ray tries before it gives up on finding one that faces it.
pub const FACING_TRIES: u32 = 8;

/// Shadow rays toward an emitter, each weighed by the light it stands for: `cos θx cos θy /
/// r²`, the form factor's integrand at its two ends. Their weighted mean is the visible share
/// of the form factor, `∫ V dF / ∫ dF`, whatever the emitter's size and distance: an unweighted
/// count would weigh a lamp's far corner as much as its near one, and a ray to the part of the
/// emitter behind the point's plane (which the form factor leaves out) weighs nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tally {
    /// Summed weights of the rays cast.
    pub weight: f32,
    /// Summed weights of those that arrived.
    pub seen: f32,
}

impl Tally {
    /// Cast a ray from `x` (geometric normal `ng`, shading normal `ns`, `x` lifted off its
    /// surface) to emitter `e`'s point at parameter `uv`. Where that point does not face `x` (it
    /// lies behind `x`'s tangent plane, or sees `x` from behind), points drawn uniformly over
    /// `e` take its place, up to [`FACING_TRIES`] in all: a ray that counted for nothing would
    /// leave the visible share to the others, or to none (a wall beside a lamp above it saw
    /// half its rays miss the lamp's front and took the other half's verdict for all).
    pub fn cast(
        &mut self,
        tracer: &Tracer,
        x: Vec3,
        (ng, ns): (Vec3, Vec3),
        e: &PatchGeom,
        uv: Vec2,
        rng: &mut Rng,
    ) {
        let mut uv = uv;
        for _ in 0..FACING_TRIES {
            let y = e.point(uv) + e.normal * tracer.epsilon();
            let d = y - x;
            let r2 = d.length_squared();
            let w = ns.dot(d).max(0.0) * (-e.normal.dot(d)).max(0.0) / (r2 * r2);
            if ng.dot(d) > 0.0 && w > 0.0 && w.is_finite() {
                self.weight += w;
                if tracer.visible(x, y) {
                    self.seen += w;
                }
                return;
            }
            uv = Vec2::new(rng.next_f32(), rng.next_f32());
        }
    }

    /// The visible share; 1 when no ray could tell (nothing of the emitter faces the point, so
    /// its form factor is 0 too).
    pub fn fraction(&self) -> f32 {
        if self.weight > 0.0 {
            (self.seen / self.weight).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// Some ray arrived.
    pub fn lit(&self) -> bool {
        self.seen > 0.0
    }

    /// Some ray was blocked.
    pub fn shadowed(&self) -> bool {
        self.seen < self.weight
    }
}

/// Emitter `e` as the point `x` (normals `(ng, ns)`, lifted off its surface) sees it: `π F(x,
/// e)` about the shading normal, its unoccluded irradiance per unit radiance, and the tally of
/// `side²` shadow rays stratified over `e`.
pub fn point_light(
    tracer: &Tracer,
    x: Vec3,
    (ng, ns): (Vec3, Vec3),
    e: &PatchGeom,
    side: u32,
    rng: &mut Rng,
) -> (f32, Tally) {
    let f = form_factor_point_patch(x, ns, e);
    let mut tally = Tally::default();
    if f <= 0.0 {
        return (0.0, tally);
    }
    for s in 0..side * side {
        let uv = Vec2::new(
            ((s % side) as f32 + rng.next_f32()) / side as f32,
            ((s / side) as f32 + rng.next_f32()) / side as f32,
        );
        tally.cast(tracer, x, (ng, ns), e, uv, rng);
    }
    (PI * f, tally)
}

/// Shadow rays per side from each point of an element toward an emitter, for `points_side`
/// points a side: at least 16 rays over the element in all.
pub fn rays_side(points_side: u32) -> u32 {
    (4 / points_side.max(1)).max(1)
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::{sampled_emitters, MAX_SAMPLED};
    use crate::rgb::Rgb;
    use crate::scene::{Camera, Material, MaterialId, Polygon, Scene};

    #[test]
    fn the_brightest_untextured_emitters_are_sampled_and_the_rest_linked() {
        // Squares of growing power along x, every other one dark.
        let square = |i: usize, e: f32| {
            let x = 3.0 * i as f32;
            let k = [
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(x + 1.0, 0.0, 0.0),
                Vec3::new(x + 1.0, 1.0, 0.0),
                Vec3::new(x, 1.0, 0.0),
            ];
            Polygon::new(&k, MaterialId(0), Rgb::splat(e), String::new()).expect("square")
        };
        let polygons: Vec<Polygon> = (0..2 * (MAX_SAMPLED + 4))
            .map(|i| square(i, if i % 2 == 0 { 1.0 + i as f32 } else { 0.0 }))
            .collect();
        let camera = Camera::look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 1.0);
        let scene = Scene::new(polygons, vec![Material::lambertian("m", Rgb::splat(0.5))], camera);
        let sampled = sampled_emitters(&scene);
        assert_eq!(sampled.len(), MAX_SAMPLED);
        // The four dimmest emitters (indices 0, 2, 4, 6) are linked; every sampled one emits.
        let expected: Vec<u32> = (8..2 * (MAX_SAMPLED as u32 + 4)).step_by(2).collect();
        assert_eq!(sampled, expected);
    }
}
