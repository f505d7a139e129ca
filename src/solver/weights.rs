//! Radiance weights of the error estimates (Cohen et al.'s ambient term): how much an error in
//! a link matters, from an estimate of the radiance it multiplies.

use super::estimate::Weights;
use crate::geometry::Tracer;
use crate::scene::Scene;

/// Radiance weights from an ambient estimate (Cohen et al.'s ambient term): each input's
/// outgoing radiance is its emission plus its reflectance times the mean emission over one
/// minus the mean reflectance; errors are measured against the mean reflected radiance.
pub fn radiance_weights(scene: &Scene, tracer: &Tracer) -> Weights {
    let mut area = 0.0f64;
    let mut emitted = 0.0f64;
    let mut reflect = 0.0f64;
    let rho: Vec<f32> = scene
        .polygons
        .iter()
        .map(|p| (scene.diffuse_of(p) + scene.material_of(p).specular).max_channel().min(1.0))
        .collect();
    // Direct light from lights that are not surfaces counts as the lit polygon's own; so does
    // that of sampled emitters, which no link carries, but not in the scene's mean emission,
    // which holds their emission already.
    let direct = super::direct::input_direct(scene, tracer);
    let own: Vec<f32> = direct
        .iter()
        .zip(&scene.polygons)
        .map(|((d, _), p)| p.emission.max_channel() + d.max_channel())
        .collect();
    for ((p, r), e) in scene.polygons.iter().zip(&rho).zip(&own) {
        area += p.area as f64;
        emitted += (e * p.area) as f64;
        reflect += (r * p.area) as f64;
    }
    let area = area.max(f64::MIN_POSITIVE);
    let e_avg = emitted / area;
    let rho_avg = (reflect / area).min(0.95);
    let ambient = e_avg / (1.0 - rho_avg);
    let radiance = own
        .iter()
        .zip(&rho)
        .zip(&direct)
        .map(|((e, r), (_, s))| e + s.max_channel() + r * ambient as f32)
        .collect();
    let mut reference = (rho_avg * ambient) as f32;
    if !(reference > 0.0 && reference.is_finite()) {
        reference = (e_avg as f32).max(f32::MIN_POSITIVE);
    }
    Weights { radiance, reference, ambient: ambient as f32 }
}
