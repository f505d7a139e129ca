//! What a point sees of the lights that are not surfaces (punctual lights and the sky), by
//! shadow rays through the [`Tracer`], and the cosine-weighted directions those rays take. Below
//! the solver and the path tracer alike: both ask the same question of the same scene, and
//! neither answers it for the other.

use std::f32::consts::PI;

use glam::Vec3;

use super::tracer::Tracer;
use crate::sampling::Rng;
use crate::scene::LightShape;

/// A punctual light as point `x` (geometric normal `ng`, shading normal `ns`) sees it, with
/// its shadow ray: the unit direction toward it and its irradiance per unit of its colour,
/// `falloff · cos θs`. `None` where it is hidden, behind the surface or out of reach.
pub fn light_at(tracer: &Tracer, light: &LightShape, x: Vec3, ng: Vec3, ns: Vec3) -> Option<(Vec3, f32)> {
    let (w, d, g) = light.toward(x)?;
    let cos = ns.dot(w);
    if cos <= 0.0 || ng.dot(w) <= 0.0 {
        return None;
    }
    let origin = x + ng * tracer.epsilon();
    let seen = if d.is_finite() { tracer.visible(origin, origin + w * d) } else { tracer.escapes(origin, w) };
    seen.then_some((w, g * cos))
}

/// The irradiance `light` gives point `x` (normal `n`) per unit of its colour, 0 where hidden.
pub fn punctual_irradiance(tracer: &Tracer, light: &LightShape, x: Vec3, n: Vec3) -> f32 {
    light_at(tracer, light, x, n, n).map_or(0.0, |(_, e)| e)
}

/// A unit direction about `n` from the cosine-weighted distribution, stratum `(i, j)` of a
/// `side`² grid jittered by `rng`.
pub fn cosine_direction(n: Vec3, (i, j): (u32, u32), side: u32, rng: &mut Rng) -> Vec3 {
    let u1 = (i as f32 + rng.next_f32()) / side as f32;
    let u2 = (j as f32 + rng.next_f32()) / side as f32;
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = n.any_orthonormal_pair();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

/// `side`² stratified cosine-weighted directions about `n`, jittered by `rng`.
pub fn cosine_directions(n: Vec3, side: u32, rng: &mut Rng) -> Vec<Vec3> {
    (0..side * side).map(|s| cosine_direction(n, (s % side, s / side), side, rng)).collect()
}

/// The sky as point `x` (normal `n`) sees it: `side`² stratified cosine-weighted rays, the
/// directions of those that leave the scene, and the irradiance per unit of colour of a sky
/// part along them, `π` times its mean weight over all the rays (so one set of rays serves
/// every part).
pub struct SkyRays {
    escaped: Vec<Vec3>,
    rays: u32,
}

impl SkyRays {
    /// Cast the rays.
    pub fn cast(tracer: &Tracer, x: Vec3, n: Vec3, side: u32, rng: &mut Rng) -> SkyRays {
        let origin = x + n * tracer.epsilon();
        let escaped =
            cosine_directions(n, side, rng).into_iter().filter(|&d| tracer.escapes(origin, d)).collect();
        SkyRays { escaped, rays: side * side }
    }

    /// True when some ray left the scene.
    pub fn any_escaped(&self) -> bool {
        !self.escaped.is_empty()
    }

    /// True when some ray did not leave the scene.
    pub fn any_blocked(&self) -> bool {
        self.escaped.len() as u32 != self.rays
    }

    /// The irradiance sky part `light` gives, per unit of its colour.
    pub fn irradiance(&self, light: &LightShape) -> f32 {
        PI * self.escaped.iter().map(|&d| light.sky_weight(d)).sum::<f32>() / self.rays as f32
    }
}
