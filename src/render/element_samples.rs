//! What the samples of one pixel sum for each element they see: their points and normals,
//! the element's detail links and sampled emitters over them, and whether they gather their
//! diffuse light again. `pixel::Pixel` fills them and turns them into terms.

use glam::Vec3;

use super::shadows::PixelShadows;
use super::surface::SurfacePoint;
use crate::geometry::Tracer;
use crate::rgb::Rgb;
use crate::sampling::Rng;
use crate::solver::emitters::Tally;
use crate::solver::Hierarchy;

impl EmitterSum {
    /// Cast sample `s`'s shadow rays (at `xs`, on `sp`) toward the emitter: the preset's
    /// `shadow_side` a side, or `penumbra_side` where the element is in its penumbra; `side` is
    /// the pixel's samples a side.
    fn cast(
        &mut self,
        tracer: &Tracer,
        h: &Hierarchy,
        (s, xs, sp): (u32, Vec3, &SurfacePoint),
        (order, side, shadow_side, penumbra_side): (&[u32], u32, u32, u32),
        rng: &mut Rng,
    ) {
        // Seen whole from every point of the element: its own rays stand (as a fully visible
        // link's verdict does), where one ray a sample would put noise along contact edges.
        if self.ff <= 0.0 || (self.mean > 0.0 && !self.partly) {
            return;
        }
        let e = &h.direct.emitter_geoms[self.emitter as usize];
        let ray_side = if self.partly { penumbra_side.max(shadow_side) } else { shadow_side };
        let mut rays = PixelShadows { rng, order, spp_side: side, ray_side };
        let t = rays.sampler(s).tally(tracer, xs, (sp.normal, sp.shading), e);
        self.tally.weight += t.weight;
        self.tally.seen += t.seen;
    }
}

/// One sampled emitter over the samples of an element in a pixel.
pub(super) struct EmitterSum {
    /// Index among the hierarchy's sampled emitters.
    pub(super) emitter: u32,
    /// The point form factor at the samples' centroid, about their mean shading normal.
    pub(super) ff: f32,
    /// The element's mean irradiance from it per unit radiance.
    pub(super) mean: f32,
    /// The element is in its penumbra.
    pub(super) partly: bool,
    /// The samples' shadow rays toward it.
    pub(super) tally: Tally,
}

/// The samples of a pixel that see one element: their count, summed points and the element's
/// detail links over them.
pub(super) struct ElementSamples {
    pub(super) element: u32,
    pub(super) count: u32,
    pub(super) sum: Vec3,
    /// Summed shading normals of the samples.
    pub(super) shading: Vec3,
    /// The samples gather their diffuse light again (see `final_gather`) instead of taking the
    /// element's radiance.
    pub(super) gathered: bool,
    /// Summed texel-over-element reflectance ratios of the samples (see `Scene::diffuse_at`).
    pub(super) texture: Rgb,
    pub(super) links: Vec<LinkSum>,
    /// The sampled emitters over them.
    pub(super) emitters: Vec<EmitterSum>,
    /// Each sample's index in the pixel, offset point and normal.
    pub(super) points: Vec<(u32, Vec3, Vec3)>,
}

impl ElementSamples {
    /// Sample `s` (at `xs`, on `sp`) of the pixel joins the element's: its shadow rays toward
    /// each sampled emitter (see [`EmitterSum::cast`]) and its point.
    pub(super) fn add_sample(
        &mut self,
        tracer: &Tracer,
        h: &Hierarchy,
        (s, xs, sp): (u32, Vec3, &SurfacePoint),
        sides: (&[u32], u32, u32, u32),
        rng: &mut Rng,
    ) {
        for sum in &mut self.emitters {
            sum.cast(tracer, h, (s, xs, sp), sides, rng);
        }
        self.points.push((s, xs, sp.normal));
    }
}

/// One detail link over the samples of an element in a pixel.
pub(super) struct LinkSum {
    /// Index into the hierarchy's detail links.
    pub(super) link: u32,
    /// The point form factor at the samples' centroid.
    pub(super) ff: f32,
    /// Sum over the samples of `ff` times the sample's visible fraction.
    pub(super) seen: f32,
    /// Some shadow ray reached the source.
    pub(super) lit: bool,
    /// Some shadow ray was blocked.
    pub(super) shadowed: bool,
}

impl LinkSum {
    pub(super) fn new(link: u32, ff: f32) -> LinkSum {
        LinkSum { link, ff, seen: 0.0, lit: false, shadowed: false }
    }

    /// One sample's visible fraction `v` of the source.
    pub(super) fn add(&mut self, v: f32) {
        self.seen += self.ff * v;
        self.lit |= v > 0.0;
        self.shadowed |= v < 1.0;
    }
}
