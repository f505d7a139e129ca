//! Ray links: on a surface that cluster links light, each element gathers its indirect light by
//! cosine-distributed rays from stratified points of its own, each ray a link to the element
//! it meets (a Monte Carlo estimate of the form factors, visibility and the geometry between
//! close members exact, which cluster links share among members by normal alone). The rays
//! are cast once and kept: every gather reads the radiance of the elements they met, so a
//! re-light gathers over them like over any other link.

use rayon::prelude::*;

use super::hierarchy::{Hierarchy, Target, NONE};
pub use super::hierarchy::{RayLinks, Rays};
use crate::geometry::light_query::cosine_direction;
use crate::geometry::patch::{locate_child, polygon_uv};
use crate::geometry::Tracer;
use crate::rgb::Rgb;
use crate::sampling::{hash_words, Rng};
use crate::scene::Scene;

/// What a ray link holds, in place of an interaction, for a ray from a point inside a closed
/// part: the element's mean leaves it out.
const ENCLOSED: u32 = NONE - 1;

/// One element's rays: what each met, and their summed direct-light corrections by emitter.
type ElementRays = (Vec<(u32, u32)>, Vec<(u32, Rgb)>);

impl Hierarchy {
    /// Cast `side²` rays from every element of the polygons cluster links light (see
    /// [`Hierarchy::clustered`]); none when `side` is 0.
    pub(super) fn compute_ray_links(&mut self, scene: &Scene, tracer: &Tracer, side: u32, seed: u64) {
        self.ray_links = RayLinks::default();
        if side == 0 || !self.clustered.iter().any(|&c| c) {
            return;
        }
        let eps = tracer.epsilon();
        let elements: Vec<u32> = (0..self.patches.len() as u32)
            .filter(|&p| {
                let patch = &self.patches[p as usize];
                let input = patch.geom.key.input as usize;
                patch.is_leaf() && self.clustered[input] && !self.rho_d[input].is_black()
            })
            .collect();
        let per_element = side * side;
        let rays: Vec<ElementRays> = elements
            .par_iter()
            .with_min_len(64)
            .map(|&e| {
                let g = &self.patches[e as usize].geom;
                let [w0, w1] = g.key.words();
                let mut rng = Rng::new(hash_words(&[seed, crate::sampling::salt::RAY_LINKS, w0, w1]));
                let mut corrections: Vec<(u32, Rgb)> = Vec::new();
                let hits = (0..per_element)
                    .map(|k| {
                        let (i, j) = (k % side, k / side);
                        let uv = glam::Vec2::new(
                            (i as f32 + rng.next_f32()) / side as f32,
                            (j as f32 + rng.next_f32()) / side as f32,
                        );
                        let x = g.point(uv) + g.normal * eps;
                        // The directions' strata are the points' transposed, so that no point
                        // looks only one way.
                        let d = cosine_direction(g.normal, (j, i), side, &mut rng);
                        match tracer.intersect(x, d, 0.0) {
                            Some(hit) if hit.front => {
                                let met = self.element_of(scene, hit.polygon, hit.point);
                                let poly = &scene.polygons[hit.polygon as usize];
                                let y = hit.point + poly.normal * eps;
                                let changes: Vec<(usize, Rgb)> = self
                                    .direct_correction(
                                        tracer,
                                        (hit.polygon, met),
                                        (y, poly.normal, poly.normal),
                                        &mut rng,
                                    )
                                    .collect();
                                for (k, c) in changes {
                                    match corrections.iter_mut().find(|(j, _)| *j == k as u32) {
                                        Some((_, sum)) => *sum += c,
                                        None => corrections.push((k as u32, c)),
                                    }
                                }
                                let node = if scene.material_of(poly).is_glossy() {
                                    self.find_node(met, Target::Patch(e)).unwrap_or(NONE)
                                } else {
                                    NONE
                                };
                                (met, node)
                            }
                            // The back of a surface: if straight out from the point is one too,
                            // the point lies inside a closed part (where parts of a model
                            // interpenetrate), sees nothing and is seen by nothing, and the
                            // element's light is its open points' mean.
                            Some(_) if tracer.intersect(x, g.normal, 0.0).is_some_and(|h| !h.front) => {
                                (NONE, ENCLOSED)
                            }
                            _ => (NONE, NONE),
                        }
                    })
                    .collect();
                (hits, corrections)
            })
            .collect();
        let mut first = vec![NONE; self.patches.len()];
        let mut all = Vec::with_capacity(elements.len() * per_element as usize);
        let mut corrections = Vec::new();
        let mut correction_start = Vec::with_capacity(elements.len() + 1);
        correction_start.push(0);
        for (&e, (h, c)) in elements.iter().zip(rays) {
            first[e as usize] = all.len() as u32;
            all.extend(h);
            corrections.extend(c);
            correction_start.push(corrections.len() as u32);
        }
        self.ray_links = RayLinks { per_element, first, hits: all, corrections, correction_start };
    }

    /// The element of input polygon `input` that holds its point `x`.
    pub fn element_of(&self, scene: &Scene, input: u32, x: glam::Vec3) -> u32 {
        let poly = &scene.polygons[input as usize];
        let mut p = self.roots[input as usize];
        let mut uv = polygon_uv(poly, x);
        let tri = poly.is_triangle();
        while !self.patches[p as usize].is_leaf() {
            let (c, local) = locate_child(tri, uv);
            p = self.patches[p as usize].children[c as usize];
            uv = local;
        }
        p
    }

    /// What element `p` gathers through its rays, at its polygon's reflectance: `ρ` times the
    /// mean radiance they met (a cosine-distributed ray stands for an equal share of the
    /// irradiance over π).
    #[inline]
    pub(super) fn ray_gathered(&self, rays: Rays<'_>, p: u32) -> Rgb {
        let met: Rgb = rays
            .hits
            .iter()
            .filter(|&&(met, _)| met != NONE)
            .map(|&(met, node)| self.linked_radiance(met, node))
            .sum();
        let first = self.direct.punctual as usize;
        let direct: Rgb =
            rays.corrections.iter().map(|&(k, c)| self.direct.colour[first + k as usize] * c).sum();
        let open = rays.hits.iter().filter(|&&(_, node)| node != ENCLOSED).count();
        let counted = if open > 0 { open } else { rays.hits.len() };
        (met + direct) * (1.0 / counted as f32) * self.rho_d[self.patches[p as usize].geom.key.input as usize]
    }
}
