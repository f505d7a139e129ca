//! The image of a view: each pixel gathers over the links into the element it sees:
//! form-factor links for the Lambertian part, eye triples (see `eye`) for the glossy part, both
//! evaluated at the pixel's own point so the image is smooth within elements. What a pixel's
//! samples sum per element they see is in `element_samples`.

use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use rayon::prelude::*;

use super::coverage::Footprints;
use super::image::Image;
use super::pixel::{edge_hints, Pixel};
use super::surface::Shading;
use crate::geometry::Tracer;
use crate::rgb::Rgb;
use crate::scene::Scene;
use crate::solver::{Hierarchy, Phase, Progress, SolveError, SolverParams};

// The view, the mesh picture and the terms live in their own modules; their paths here stay as
// they were.
pub use super::eye::View;
pub use super::mesh::render_mesh;
pub use super::terms::{Term, TermKind};

/// A computed view as terms: what [`render_image`] sums, kept so that a new emission only
/// re-weighs (see [`ViewTransport::image`]).
#[derive(Clone, Debug)]
pub struct ViewTransport {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `terms[start[p]..start[p + 1]]` make pixel `p` (row-major).
    pub start: Vec<u32>,
    /// The terms, merged within each pixel.
    pub terms: Vec<Term>,
    /// The clusters whose intensity terms read, each with its direction.
    pub cluster_sources: Vec<(u32, Vec3)>,
}

impl ViewTransport {
    /// The image under the hierarchy's current solution.
    pub fn image(&self, h: &Hierarchy) -> Image {
        // The per-point correction of an element's radiance can undershoot in a deep shadow by
        // a rounding's worth.
        let pixels = self.pixel_sums(h).into_iter().map(Rgb::non_negative).collect();
        Image { width: self.width, height: self.height, pixels }
    }

    /// Each pixel's summed terms under the hierarchy's current solution, before the image
    /// raises a rounding's undershoot to zero: what tests of the sums' sign read.
    pub fn pixel_sums(&self, h: &Hierarchy) -> Vec<Rgb> {
        let clusters = h.cluster_intensities(&self.cluster_sources);
        (0..self.start.len() - 1)
            .into_par_iter()
            .with_min_len(256)
            .map(|p| {
                let (s, e) = (self.start[p] as usize, self.start[p + 1] as usize);
                self.terms[s..e].iter().map(|t| t.value(h, &clusters)).sum::<Rgb>()
            })
            .collect()
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.start.capacity() * 4 + self.terms.capacity() * std::mem::size_of::<Term>()
    }
}

/// Run `f` on the terms of every pixel, rows in parallel; `None` when cancelled.
fn for_pixels<T: Send>(
    shading: Shading<'_>,
    view: &View,
    (width, height): (u32, u32),
    params: &SolverParams,
    progress: &dyn Progress,
    f: impl Fn(&[Term]) -> T + Sync,
) -> Result<Vec<T>, SolveError> {
    let Shading { scene, tracer, h } = shading;
    if !scene.has_emitter() {
        // Nothing emits, so every pixel is black: no rays to cast.
        return Ok((0..width as usize * height as usize).map(|_| f(&[])).collect());
    }
    let hints = edge_hints(scene, tracer, h, &view.camera, (width, height));
    let footprints = Footprints::of_view(scene, &view.camera, (width, height));
    let rows: Vec<Option<Vec<T>>> = (0..height)
        .into_par_iter()
        .map(|y| {
            if progress.cancelled() {
                return None;
            }
            let mut terms = Vec::new();
            let row = (0..width)
                .map(|x| {
                    let hint = hints[(y * width + x) as usize];
                    Pixel::new(shading, view, ((width, height), (x, y)), params, &footprints)
                        .terms(hint, &mut terms);
                    f(&terms)
                })
                .collect();
            if y % 16 == 0 {
                progress.report(Phase::Image, y as f32 / height as f32);
            }
            Some(row)
        })
        .collect();
    let mut out = Vec::with_capacity(width as usize * height as usize);
    for row in rows {
        out.extend(row.ok_or(SolveError::Cancelled)?);
    }
    Ok(out)
}

/// A [`Progress`] that also stops the pixels when their terms pass the room the job's memory
/// bound leaves, or the process its budget.
struct TermBudget<'p> {
    inner: &'p dyn Progress,
    used: &'p AtomicUsize,
    room: usize,
}

impl TermBudget<'_> {
    fn over(&self) -> bool {
        self.used.load(Ordering::Relaxed) > self.room || crate::memory::over_budget().is_some()
    }
}

impl Progress for TermBudget<'_> {
    fn report(&self, phase: Phase, fraction: f32) {
        self.inner.report(phase, fraction);
    }
    fn cancelled(&self) -> bool {
        self.inner.cancelled() || self.over()
    }
}

/// Render the image of `view` over the solved hierarchy `h`: `spp_side²` jittered samples a
/// pixel, box filtered, and more (see `pixel::Pixel::terms`) where the pixel straddles an edge between
/// surfaces.
pub fn render_image(
    scene: &Scene,
    tracer: &Tracer,
    h: &Hierarchy,
    view: &View,
    (width, height): (u32, u32),
    params: &SolverParams,
    progress: &dyn Progress,
) -> Result<Image, SolveError> {
    let clusters = h.cluster_intensities(&view.cluster_sources);
    let shading = Shading { scene, tracer, h };
    let pixels = for_pixels(shading, view, (width, height), params, progress, |terms| {
        terms.iter().map(|t| t.value(h, &clusters)).sum::<Rgb>().non_negative()
    })?;
    Ok(Image { width, height, pixels })
}

/// The view as terms (the same samples and decisions as [`render_image`]), so that a change of
/// emission re-weighs them instead of shading again: `transport.image(&relit)` equals what
/// `render_image` gives over the relit hierarchy, but for which links are re-evaluated per pixel
/// (chosen by the radiance of the first solution).
pub fn render_transport(
    scene: &Scene,
    tracer: &Tracer,
    h: &Hierarchy,
    view: &View,
    (width, height): (u32, u32),
    params: &SolverParams,
    progress: &dyn Progress,
) -> Result<ViewTransport, SolveError> {
    // The terms are held twice (per pixel, then joined), with the pixels' own vectors: they
    // must fit in what the job's memory bound leaves beside the hierarchy and the view.
    let per_term = 2 * std::mem::size_of::<Term>();
    let room = params.max_memory_mb.saturating_mul(1_000_000).saturating_sub(h.bytes() + view.bytes());
    let used = AtomicUsize::new(
        (width as usize * height as usize).saturating_mul(std::mem::size_of::<Vec<Term>>() + 4),
    );
    let watch = TermBudget { inner: progress, used: &used, room };
    let shading = Shading { scene, tracer, h };
    let per_pixel = for_pixels(shading, view, (width, height), params, &watch, |terms| {
        let mut merged: Vec<Term> = terms.to_vec();
        merged.sort_by_key(|t| (t.kind, t.src, t.node));
        merged.dedup_by(|b, a| {
            let same = (a.kind, a.src, a.node) == (b.kind, b.src, b.node);
            if same {
                a.w += b.w;
            }
            same
        });
        used.fetch_add(merged.len() * per_term, Ordering::Relaxed);
        merged
    });
    let per_pixel = match per_pixel {
        Err(SolveError::Cancelled) if watch.over() => {
            crate::solver::check_process_memory()?;
            return Err(SolveError::Limit {
                what: "MB of memory (the image's terms)",
                limit: params.max_memory_mb,
            });
        }
        other => other?,
    };
    let mut start = Vec::with_capacity(per_pixel.len() + 1);
    let mut terms = Vec::with_capacity(per_pixel.iter().map(Vec::len).sum());
    start.push(0u32);
    for p in per_pixel {
        terms.extend(p);
        start.push(terms.len() as u32);
    }
    Ok(ViewTransport { width, height, start, terms, cluster_sources: view.cluster_sources.clone() })
}
