//! The direct light of lights that are not surfaces (punctual lights, the sky) at a pixel
//! sample: the element carries each light's mean irradiance over it; a sample replaces that
//! mean by the light at its own point (one shadow ray a punctual light), adds the glossy
//! reflection toward the eye (a point light's highlight exactly, the sky's by sampling the
//! lobe), and a camera ray that leaves the scene sees the sky.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use super::surface::{Shading, SurfacePoint};
use super::terms::{Term, TermKind};
use crate::brdf::{glossy_lobe, HalfVectorLobe};
use crate::geometry::light_query::{light_at, SkyRays};
use crate::geometry::Tracer;
use crate::rgb::Rgb;
use crate::sampling::Rng;
use crate::scene::Scene;

/// Lobe samples per pixel sample per side for the sky's glossy reflection.
const SKY_LOBE_SIDE: u32 = 2;
/// Rays per pixel sample per side for the sky's diffuse light on an element that sees part
/// of the sky.
const SKY_PIXEL_SIDE: u32 = 4;

/// The terms of the lights at sample `sp`, seen from `eye`, on element `p` (whose mean of each
/// light is in its radiance when `element_counted`); `texture` scales the diffuse part (the
/// texel over the polygon's reflectance).
pub(super) fn light_terms(
    Shading { scene, tracer, h }: Shading<'_>,
    sp: &SurfacePoint,
    (p, element_counted): (u32, bool),
    texture: Rgb,
    eye: Vec3,
    rng: &mut Rng,
    terms: &mut Vec<Term>,
) {
    if scene.lights.is_empty() {
        return;
    }
    let input = sp.input as usize;
    let m = scene.material_of(&scene.polygons[input]);
    let rho_d = h.rho_d[input] * texture * (1.0 / PI);
    let wr = (eye - sp.point).normalize_or_zero();
    let (n, ng) = (sp.shading, sp.normal);
    // The sky's glossy reflection: one set of lobe samples serves every part of the sky; so
    // does one set of rays its diffuse light where the element sees only part of it.
    let mut lobe: Option<Vec<(Vec3, f32)>> = None;
    let mut seen: Option<SkyRays> = None;
    let partly = element_counted && h.direct.sky_partly(p);
    for (li, light) in scene.lights.iter().enumerate() {
        let mean = if element_counted { h.direct.stored(p, li as u32) } else { 0.0 };
        let w = if light.shape.is_sky() {
            // Diffuse: the element's mean stands where it sees all of the sky or none.
            let diffuse = if partly {
                let rays =
                    seen.get_or_insert_with(|| SkyRays::cast(tracer, sp.point, ng, SKY_PIXEL_SIDE, rng));
                rho_d * (rays.irradiance(&light.shape) - mean)
            } else {
                Rgb::BLACK
            };
            if !m.is_glossy() {
                diffuse
            } else {
                let samples = lobe.get_or_insert_with(|| sky_lobe(tracer, m, sp.point, (ng, n), wr, rng));
                let sum: f32 = samples.iter().map(|&(wi, f)| f * light.shape.sky_weight(wi)).sum();
                diffuse + m.specular * (sum / (SKY_LOBE_SIDE * SKY_LOBE_SIDE) as f32)
            }
        } else {
            match light_at(tracer, &light.shape, sp.point, ng, n) {
                Some((wi, e)) => {
                    let glossy = if m.is_glossy() {
                        e * glossy_lobe(n, wi, wr, m.exponent, m.theta_bound)
                    } else {
                        0.0
                    };
                    rho_d * (e - mean) + m.specular * glossy
                }
                None => rho_d * -mean,
            }
        };
        if w != Rgb::BLACK {
            terms.push(Term { src: li as u32, node: u32::MAX, kind: TermKind::Light, w });
        }
    }
}

/// The terms of a camera ray along `dir` that leaves the scene: the sky it sees.
pub(super) fn sky_terms(scene: &Scene, dir: Vec3, terms: &mut Vec<Term>) {
    for (li, light) in scene.lights.iter().enumerate() {
        let w = light.shape.sky_weight(dir);
        if w > 0.0 {
            terms.push(Term { src: li as u32, node: u32::MAX, kind: TermKind::Light, w: Rgb::splat(w) });
        }
    }
}

/// `SKY_LOBE_SIDE²` stratified samples of the Blinn half-vector distribution
/// `(α + 1) / 2π cos^α θm` at `x` that leave the scene, each with `fg(wi, wr) cos θi / pdf`:
/// a sky part of weight `w` reflects `Σ f w(wi) / SKY_LOBE_SIDE²` toward `wr`.
fn sky_lobe(
    tracer: &Tracer,
    m: &crate::scene::Material,
    x: Vec3,
    (ng, n): (Vec3, Vec3),
    wr: Vec3,
    rng: &mut Rng,
) -> Vec<(Vec3, f32)> {
    let lobe = HalfVectorLobe::new(n, n.any_orthonormal_pair(), m.exponent);
    let origin = x + ng * tracer.epsilon();
    let side = SKY_LOBE_SIDE;
    let mut out = Vec::new();
    for i in 0..side {
        for j in 0..side {
            let u1 = (i as f32 + rng.next_f32()) / side as f32;
            let u2 = (j as f32 + rng.next_f32()) / side as f32;
            let Some((wi, pdf)) = lobe.reflect(wr, Vec2::new(u1, u2)) else {
                continue;
            };
            let cos_i = n.dot(wi);
            if cos_i <= 0.0 || ng.dot(wi) <= 0.0 {
                continue;
            }
            if pdf > 0.0 && tracer.escapes(origin, wi) {
                out.push((wi, glossy_lobe(n, wi, wr, m.exponent, m.theta_bound) * cos_i / pdf));
            }
        }
    }
    out
}
