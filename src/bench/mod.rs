//! Measurements behind `trirad bench`: growth of triples with the number of elements (the
//! paper's Figures 7 and 8), solve timings, and the speed/accuracy trade ([`trade`], [`plot`]).

pub mod plot;
pub mod scale;
pub mod trade;

use serde::Serialize;

use crate::pipeline::{render_scene, RenderError, RenderSettings};
use crate::scene::Scene;
use crate::solver::{Quality, Silent, SolverParams};

/// One point of a growth curve.
#[derive(Clone, Debug, Serialize)]
pub struct GrowthPoint {
    /// Aeps of the run (fraction of the squared scene size).
    pub aeps: f32,
    /// `n`: elements at the finest subdivision Aeps allows, summed over the inputs.
    pub n: f64,
    /// Elements the refinement made.
    pub elements: usize,
    /// Linked triples (glossy, including those toward the eye) plus form-factor links.
    pub triples: usize,
}

/// The finest element count Aeps allows over the whole scene.
pub fn finest_elements(scene: &Scene, aeps_abs: f32) -> f64 {
    crate::pipeline::finest_element_counts(scene, aeps_abs).iter().sum()
}

/// Triples against `n` for `scene`: error bounds fixed at `eps` (Feps = Seps, the paper's 0.1),
/// Aeps divided by 4 at each of `steps` points from `aeps0`.
pub fn growth(scene: &Scene, eps: f32, aeps0: f32, steps: usize) -> Result<Vec<GrowthPoint>, RenderError> {
    let mut out = Vec::new();
    let mut aeps = aeps0;
    for _ in 0..steps {
        let params =
            SolverParams { feps: eps, seps: eps, ceps: eps, aeps, spp_side: 1, ..Quality::Normal.params() };
        let settings = RenderSettings { width: 16, height: 16, params, ..RenderSettings::default() };
        let r = render_scene(scene, &settings, &Silent)?;
        out.push(GrowthPoint {
            aeps,
            n: finest_elements(scene, settings.params.aeps_area(scene)),
            elements: r.stats.elements,
            triples: r.stats.triples,
        });
        aeps /= 4.0;
    }
    Ok(out)
}

/// Least-squares slope of `log(triples)` against `log(n)` over the last `last` points.
pub fn log_log_slope(points: &[GrowthPoint], last: usize) -> f64 {
    let pts: Vec<(f64, f64)> =
        points.iter().rev().take(last).map(|p| (p.n.ln(), (p.triples.max(1) as f64).ln())).collect();
    let m = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / m, sy / m);
    let num: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Timings of one sample scene's solve: refinement (hierarchy and eye triples) plus gathering,
/// the figure the performance targets name, over `reps` runs.
#[derive(Clone, Debug, Serialize)]
pub struct SolveTiming {
    /// Scene name.
    pub scene: String,
    /// Elements (hierarchy and eye refinement).
    pub elements: usize,
    /// Linked triples.
    pub triples: usize,
    /// Median seconds of refine + gather.
    pub median_s: f64,
    /// Fastest run.
    pub min_s: f64,
    /// Median seconds of the image at the given size.
    pub image_s: f64,
    /// Memory of the hierarchy and view in MB.
    pub peak_mb: f64,
}

/// Time `reps` renders of `scene` with `settings`.
pub fn solve_timing(
    name: &str,
    scene: &Scene,
    settings: &RenderSettings,
    reps: usize,
) -> Result<SolveTiming, RenderError> {
    let mut solve = Vec::new();
    let mut image = Vec::new();
    let mut last = None;
    for _ in 0..reps.max(1) {
        let r = render_scene(scene, settings, &Silent)?;
        solve.push(r.stats.timings_s.refine + r.stats.timings_s.gather);
        image.push(r.stats.timings_s.image);
        last = Some(r.stats);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let stats = last.unwrap_or_default();
    Ok(SolveTiming {
        scene: name.to_string(),
        elements: stats.elements,
        triples: stats.triples,
        min_s: solve.iter().copied().fold(f64::INFINITY, f64::min),
        median_s: median(&mut solve),
        image_s: median(&mut image),
        peak_mb: stats.peak_mb,
    })
}

/// Growth curves of `scene` with every glossy material's exponent set to each of `exponents`
/// in turn (the paper's Figures 7 and 8 for 25, 100 and 500).
pub fn growth_by_exponent(
    scene: &Scene,
    exponents: &[f32],
    eps: f32,
    aeps0: f32,
    steps: usize,
) -> Result<Vec<(f32, Vec<GrowthPoint>)>, RenderError> {
    exponents
        .iter()
        .map(|&e| {
            let mut s = scene.clone();
            for m in s.materials.iter_mut().filter(|m| m.is_glossy()) {
                m.exponent = e;
            }
            growth(&s, eps, aeps0, steps).map(|g| (e, g))
        })
        .collect()
}
