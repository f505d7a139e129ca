//! Receivers split where the sky's visibility varies over them. The sky is not a patch, so
//! no link refines a receiver against it; yet a floor under a table, or a back plane behind
//! panels, sees much of the sky at one end and little at the other, and one element would
//! spread its mean over both. The test is the link criterion with the sky as the source: the
//! sky at unit radiance over the hemisphere (form factor 1), `ΔF` the spread of the visible
//! cosine-weighted fraction over the patch, weighed by the receiver's reflectance over the
//! reference radiance, against `feps`. The points share one set of directions, so a patch that
//! sees all of the sky, or none, has no spread to mistake for noise.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::RefineContext;
use crate::geometry::light_query::cosine_directions;
use crate::geometry::{PatchGeom, PatchKey};
use crate::sampling::{hash_words, Rng};
use crate::solver::estimate::splittable;

/// Directions per side shared by a patch's test points.
const DIRECTION_SIDE: u32 = 4;
/// Where the test points sit in the patch's parameter square, per axis: near its corners, mid
/// edges and its centre.
const POINT_AT: [f32; 3] = [0.1, 0.5, 0.9];

impl RefineContext<'_> {
    /// The patches below the input polygons that the sky's varying visibility splits, as the
    /// leaves of their splits (empty without a sky).
    pub(super) fn refine_sky(&self) -> Vec<PatchKey> {
        let sky: Vec<_> =
            self.scene.lights.iter().filter(|l| l.shape.is_sky() && !l.intensity.is_black()).collect();
        if sky.is_empty() {
            return Vec::new();
        }
        let weight = |d: Vec3| sky.iter().map(|l| l.shape.sky_weight(d)).sum::<f32>();
        (0..self.inputs.len())
            .into_par_iter()
            .filter(|&k| {
                self.inputs[k].rho_d.max_channel() > 0.0 && splittable(&self.inputs[k].root, self.aeps_abs)
            })
            .flat_map_iter(|k| {
                let scale = self.inputs[k].rho_d.max_channel() / self.weights.reference;
                let mut leaves = Vec::new();
                let mut stack = vec![self.inputs[k].root];
                while let Some(g) = stack.pop() {
                    if splittable(&g, self.aeps_abs)
                        && scale * self.sky_spread(&g, &weight) > self.params.feps
                    {
                        stack.extend(g.children());
                    } else if g.key.depth > 0 {
                        leaves.push(g.key);
                    }
                }
                leaves
            })
            .collect()
    }

    /// The spread (largest minus smallest) of the sky's cosine-weighted visible fraction over
    /// nine points of `g`, each direction weighed by `weight`.
    fn sky_spread(&self, g: &PatchGeom, weight: &impl Fn(Vec3) -> f32) -> f32 {
        let [a, b] = g.key.words();
        let mut rng = Rng::new(hash_words(&[self.params.seed, crate::sampling::salt::SKY_SPREAD, a, b]));
        let dirs = cosine_directions(g.normal, DIRECTION_SIDE, &mut rng);
        let eps = self.tracer.epsilon();
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for u in POINT_AT {
            for v in POINT_AT {
                let origin = g.point(Vec2::new(u, v)) + g.normal * eps;
                let seen: f32 =
                    dirs.iter().filter(|&&d| self.tracer.escapes(origin, d)).map(|&d| weight(d)).sum();
                let f = seen / dirs.len() as f32;
                lo = lo.min(f);
                hi = hi.max(f);
            }
        }
        hi - lo
    }
}
