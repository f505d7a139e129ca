//! The shadow rays of a pixel's samples toward the sources they see in part: one layout per
//! pixel ([`PixelShadows`]), one sampler per eye sample ([`ShadowSampler`]), shared by every
//! part of the pixel's shading that casts them.

use glam::{Vec2, Vec3};

use crate::geometry::{PatchGeom, Tracer};
use crate::sampling::Rng;
use crate::solver::emitters::Tally;

/// Shadow rays toward partly visible sources, stratified over the source across all the eye
/// samples of a pixel: sample `(sx, sy)`'s ray `(rx, ry)` takes stratum
/// `(rx * spp_side + sx, ry * spp_side + sy)` of a `(ray_side * spp_side)²` grid, so each sample
/// sees the whole source and the pixel covers every stratum once.
pub(super) struct ShadowSampler<'r> {
    pub(super) rng: &'r mut Rng,
    sample: (u32, u32),
    spp_side: u32,
    ray_side: u32,
}

/// How a pixel's shadow rays are laid out: its random numbers, which stratum each sample takes
/// (a permutation of the samples), its samples per side and the rays per side of each sample.
pub(super) struct PixelShadows<'r> {
    pub(super) rng: &'r mut Rng,
    pub(super) order: &'r [u32],
    pub(super) spp_side: u32,
    pub(super) ray_side: u32,
}

impl PixelShadows<'_> {
    /// The shadow sampler of the pixel's sample `s` (row-major over its `spp_side²`).
    pub(super) fn sampler(&mut self, s: u32) -> ShadowSampler<'_> {
        let s = self.order.get(s as usize).copied().unwrap_or(s);
        let sample = (s % self.spp_side, s / self.spp_side);
        ShadowSampler { rng: self.rng, sample, spp_side: self.spp_side, ray_side: self.ray_side }
    }
}

impl ShadowSampler<'_> {
    /// This sample's shadow rays toward sampled emitter `e` from `x` (normals `(ng, ns)`).
    pub(super) fn tally(&mut self, tracer: &Tracer, x: Vec3, normals: (Vec3, Vec3), e: &PatchGeom) -> Tally {
        let n = (self.ray_side * self.spp_side) as f32;
        let mut tally = Tally::default();
        for ry in 0..self.ray_side {
            for rx in 0..self.ray_side {
                let gx = (rx * self.spp_side + self.sample.0) as f32;
                let gy = (ry * self.spp_side + self.sample.1) as f32;
                let uv = Vec2::new((gx + self.rng.next_f32()) / n, (gy + self.rng.next_f32()) / n);
                tally.cast(tracer, x, normals, e, uv, self.rng);
            }
        }
        tally
    }

    /// The share of this sample's shadow rays from `x` (normal `normal`) toward `src` that reach
    /// it, counting only rays between points that face each other (1 when none do).
    pub(super) fn visible_fraction(
        &mut self,
        tracer: &Tracer,
        x: Vec3,
        normal: Vec3,
        src: &PatchGeom,
    ) -> f32 {
        let n = (self.ray_side * self.spp_side) as f32;
        let eps = tracer.epsilon();
        let (mut seen, mut facing) = (0u32, 0u32);
        for ry in 0..self.ray_side {
            for rx in 0..self.ray_side {
                let gx = (rx * self.spp_side + self.sample.0) as f32;
                let gy = (ry * self.spp_side + self.sample.1) as f32;
                let uv = Vec2::new((gx + self.rng.next_f32()) / n, (gy + self.rng.next_f32()) / n);
                let y = src.point(uv) + src.normal * eps;
                // Only rays between points that face each other count: the point form factor
                // already clips away the part of the source behind the receiver's plane (or
                // facing away), and a ray to it would be read as a shadow a second time.
                if normal.dot(y - x) <= 0.0 || src.normal.dot(x - y) <= 0.0 {
                    continue;
                }
                facing += 1;
                if tracer.visible(x, y) {
                    seen += 1;
                }
            }
        }
        if facing == 0 {
            1.0
        } else {
            seen as f32 / facing as f32
        }
    }
}
