//! The hierarchical three-point solver of Aupperle and Hanrahan (sections 2-4).
//!
//! Pure and synchronous: no threads of its own beyond rayon's pool, no I/O. The caller passes a
//! [`Progress`] for progress reports and cancellation.
//!
//! What is modelled follows what the scene needs (`docs/CONTRACTS.md`, "Model only what a scene
//! requires"): every patch carries one direction-independent radiance `B` (emission plus its
//! Lambertian part, gathered through form factors, `R_kji = ρ_j F_ji`), and only a glossy
//! reflector `j` gets interactions `jk` whose glossy radiance is gathered over three-point
//! triples (`R_kji = π F_ji S_kji` with `S` the glossy lobe alone).

mod assemble;
pub mod direct;
pub mod emitters;
pub mod estimate;
mod expand;
mod gather;
mod gather_cluster;
mod hierarchy;
pub mod importance;
mod interactions;
pub mod links;
mod params;
pub mod ray_links;
pub mod refine;
mod weights;

pub use estimate::{canonical_split, Side, Weights};
pub use expand::DETAIL_SPREAD;
pub use hierarchy::{DLink, Hierarchy, Member, Node, Patch, Target};
pub use links::{ClusterLink, DiffuseLink, End, PriorRadiance, TripleLink};
pub use params::{ImportanceMode, Quality, SolverParams};
pub use refine::RefineContext;
pub use weights::radiance_weights;

use serde::{Deserialize, Serialize};

/// The phases a render goes through, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Importing the scene.
    Load,
    /// Refining the interaction hierarchy.
    Refine,
    /// Gathering and push/pull iterations.
    Gather,
    /// Computing the view.
    Image,
}

/// Progress reports and cancellation, passed in by the caller.
pub trait Progress: Sync {
    /// Work in `phase` is `fraction` (0..=1) done.
    fn report(&self, _phase: Phase, _fraction: f32) {}
    /// True when the caller wants the work stopped.
    fn cancelled(&self) -> bool {
        false
    }
}

/// A [`Progress`] that reports nowhere and never cancels.
pub struct Silent;

impl Progress for Silent {}

/// Why solving stopped without a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// The caller cancelled.
    #[error("cancelled")]
    Cancelled,
    /// Refinement would pass a configured limit.
    #[error("refinement passed the limit of {limit} {what}: loosen feps/seps or raise aeps")]
    Limit {
        /// What ran out: "elements", "triples", "element links" or "MB of link memory".
        what: &'static str,
        /// The limit.
        limit: usize,
    },
    /// The whole process's heap passed its budget (other renders share it).
    #[error(
        "the process passed its memory budget of {limit} MB while this render ran (renders at once share it): \
         retry later, or ask for less (a coarser quality, a smaller image)"
    )]
    ProcessMemory {
        /// The budget in MB.
        limit: usize,
    },
    /// Parameters out of range.
    #[error("invalid solver parameter: {0}")]
    Invalid(String),
    /// The gathered radiance passed what a float holds (emission near 10^38).
    #[error("the solution overflowed (radiance past 3.4e38): lower the emission or light strengths")]
    Overflow,
}

/// The heap checked against the process budget (see [`crate::memory`]).
pub fn check_process_memory() -> Result<(), SolveError> {
    match crate::memory::over_budget() {
        Some(limit) => Err(SolveError::ProcessMemory { limit }),
        None => Ok(()),
    }
}

pub use gather::{common_scale, IterationReport};

use std::sync::Arc;
use std::time::Instant;

use crate::geometry::cluster::ClusterTree;

use crate::geometry::Tracer;
use crate::scene::Scene;
use importance::ViewImportance;

/// What a solve did, for the statistics.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SolveReport {
    /// Seconds spent refining.
    pub refine_s: f64,
    /// Seconds spent gathering.
    pub gather_s: f64,
    /// Gathers done.
    pub iterations: u32,
    /// Relative change of the last gather.
    pub residual: f32,
}

/// Refine `scene` into a hierarchy of patches, interactions and links (section 3.2).
pub fn refine(
    scene: &Scene,
    tracer: &Tracer,
    params: &SolverParams,
    progress: &dyn Progress,
) -> Result<Hierarchy, SolveError> {
    refine_for_view(scene, tracer, params, None, progress)
}

/// [`refine`] with each link's and triple's error weighed by its receiver's `importance` for
/// one camera (`None`: every receiver counts whole, as [`refine`]).
pub fn refine_for_view(
    scene: &Scene,
    tracer: &Tracer,
    params: &SolverParams,
    importance: Option<&ViewImportance>,
    progress: &dyn Progress,
) -> Result<Hierarchy, SolveError> {
    params.validate()?;
    // Refinement sees every emitter at unit radiance: the mesh then depends on the geometry,
    // the materials and which polygons emit, not on how brightly or in what colour, so a
    // re-light over a cached hierarchy gathers over exactly the links a fresh solve with the
    // new light would refine. (Emitters of very different brightness are weighed alike.)
    let unit = unit_emission(scene);
    let tree = Arc::new(ClusterTree::new(scene));
    if params.refine_passes < 2 {
        let ctx = RefineContext::new(&unit, &tree, tracer, params)
            .with_importance(importance)
            .with_progress(progress);
        let refined = ctx.refine_all(progress)?;
        return Hierarchy::assemble(scene, tree.clone(), tracer, params, ctx.aeps_abs, &refined);
    }
    // The first pass only weighs the second's sources: its glossy triples need not be fine
    // (at the second's tolerances it took half the refinement time and made more triples).
    let ctx = RefineContext::new(&unit, &tree, tracer, params)
        .with_triple_tolerance(params.first_pass_tolerance)
        .with_importance(importance)
        .with_progress(progress);
    let refined = ctx.refine_all(progress)?;
    // Second pass: solve the first hierarchy and refine again weighing each source by its
    // solved radiance and the spread of it (see `RefineContext::with_prior`).
    // Its rays would only weigh too: its clustered elements gather through their links.
    let weighing = SolverParams { ray_links: 0, ..params.clone() };
    let mut first = Hierarchy::assemble(&unit, tree.clone(), tracer, &weighing, ctx.aeps_abs, &refined)?;
    drop(refined);
    first.iterate(params.max_iterations, params.tolerance, progress)?;
    let prior = first.prior_radiance();
    drop(first);
    let ctx = RefineContext::new(&unit, &tree, tracer, params)
        .with_prior(&prior)
        .sharing_pair_values_with(&ctx)
        .with_importance(importance)
        .with_progress(progress);
    let refined = ctx.refine_all(progress)?;
    Hierarchy::assemble(scene, tree.clone(), tracer, params, ctx.aeps_abs, &refined)
}

/// The parts in order as one vector, allocated once at its length: collecting a flattened
/// iterator grows by doubling (the links of a large glossy room, a few hundred MB, were held
/// two to three times over at the peak), and each part is freed as soon as it is moved.
pub(crate) fn concat<T>(parts: Vec<Vec<T>>) -> Vec<T> {
    let mut all = Vec::with_capacity(parts.iter().map(Vec::len).sum());
    for part in parts {
        all.extend(part);
    }
    all
}

/// `scene` with every emitter's radiance set to 1 (what refinement weighs by), and every other
/// light at the strength that gives irradiance π where it is typically seen (as a unit emitter
/// filling the hemisphere would): a point or spot light a quarter of the scene's diagonal away,
/// a directional light facing the surface; the sky at unit radiance.
fn unit_emission(scene: &Scene) -> Scene {
    use crate::rgb::Rgb;
    use crate::scene::LightShape;
    let mut unit = scene.clone();
    for p in &mut unit.polygons {
        if !p.emission.is_black() {
            p.emission = Rgb::splat(1.0);
        }
    }
    let typical = 0.25 * scene.scale();
    for l in &mut unit.lights {
        if !l.intensity.is_black() {
            l.intensity = Rgb::splat(match l.shape {
                LightShape::Point { .. } | LightShape::Spot { .. } => {
                    std::f32::consts::PI * typical * typical
                }
                LightShape::Directional { .. } => std::f32::consts::PI,
                LightShape::SkyZenith | LightShape::SkyHorizon => 1.0,
            });
        }
    }
    unit
}

/// Refine and gather to convergence: the whole view-independent solution.
pub fn solve(
    scene: &Scene,
    tracer: &Tracer,
    params: &SolverParams,
    progress: &dyn Progress,
) -> Result<(Hierarchy, SolveReport), SolveError> {
    solve_for_view(scene, tracer, params, None, progress)
}

/// [`solve`] refined for one camera's `importance` (see [`refine_for_view`]).
pub fn solve_for_view(
    scene: &Scene,
    tracer: &Tracer,
    params: &SolverParams,
    importance: Option<&ViewImportance>,
    progress: &dyn Progress,
) -> Result<(Hierarchy, SolveReport), SolveError> {
    let t0 = Instant::now();
    let mut h = refine_for_view(scene, tracer, params, importance, progress)?;
    let refine_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let it = h.iterate(params.max_iterations, params.tolerance, progress)?;
    Ok((
        h,
        SolveReport {
            refine_s,
            gather_s: t1.elapsed().as_secs_f64(),
            iterations: it.iterations,
            residual: it.residual,
        },
    ))
}

#[cfg(test)]
mod tests {
    #[test]
    fn concat_keeps_the_parts_order_and_allocates_exactly_their_length() {
        let mut parts = vec![Vec::with_capacity(64), vec![3, 4, 5], Vec::new(), vec![6]];
        parts[0].extend([1, 2]);
        let all = super::concat(parts);
        assert_eq!(all, [1, 2, 3, 4, 5, 6]);
        assert_eq!(all.capacity(), 6);
    }
}
