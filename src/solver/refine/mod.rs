//! Refinement (section 3.2): `refine` over patch pairs for Lambertian receivers and over
//! interaction pairs `(ij, jk)` for glossy reflectors, linking when the error estimates are
//! under their bounds and otherwise splitting the patch `SubdivS` / `SubdivG` choose.
//!
//! Refinement of each input pair (or input triple family) is independent and runs in parallel;
//! links name patches by [`PatchKey`], so no shared state is needed and the result does not
//! depend on the thread count.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use glam::Vec3;
use rayon::prelude::*;

use super::estimate::{
    canonical_split, form_factor_error, in_front_of, pair_disk_form_factor, patch_form_factor, visibility,
    Side, TripleTolerances, Weights,
};
use super::gather_cluster::Carrier;
use super::importance::ViewImportance;
use super::links::{ClusterLink, DiffuseLink, End, NearLink, PriorRadiance, Refined, TripleLink};
use super::weights::radiance_weights;
use super::{Phase, Progress, SolveError, SolverParams};
use crate::geometry::cluster::ClusterTree;
use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::rgb::Rgb;
use crate::scene::Scene;

mod cluster;
mod ends;
mod glossy;
mod lobe_mean;
mod memo;
mod sky;
mod triples;

/// Per-input-polygon facts the refinement reads often.
#[derive(Clone, Debug)]
struct InputInfo {
    root: PatchGeom,
    rho_d: Rgb,
    rho_s: Rgb,
    alpha: f32,
    theta_bound: f32,
    emits: bool,
    /// Its emission (max channel) when it is a sampled emitter, else 0: what its links into
    /// Lambertian receivers do not carry (see `solver::emitters`).
    sampled_emission: f32,
}

/// Everything refinement reads: scene, tracer, parameters, weights.
pub struct RefineContext<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The cluster tree over the scene's polygons.
    pub tree: &'a ClusterTree,
    /// Ray casting for visibility.
    pub tracer: &'a Tracer,
    /// The knobs.
    pub params: SolverParams,
    /// Aeps in scene units (area).
    pub aeps_abs: f32,
    /// Radiance weights.
    pub weights: Weights,
    /// A first solution whose radiances weigh the sources instead of the ambient estimate.
    prior: Option<&'a PriorRadiance>,
    /// Each receiver's importance for one camera (`None`: every receiver counts whole).
    importance: Option<&'a ViewImportance>,
    /// Each cluster's importance: the largest of its members' (empty without importance).
    cluster_importance: Vec<f32>,
    inputs: Vec<InputInfo>,
    links: AtomicUsize,
    over_limit: AtomicBool,
    over_process: AtomicBool,
    /// Whose cancellation stops the refinement inside its recursions, not only between pairs
    /// (a pair of a large glossy room can take seconds).
    progress: Option<&'a dyn Progress>,
    /// Each reflector's exposed points, found once (see `exposed_visibility`): a partly
    /// enclosed reflector is in a triple with every source it sees.
    exposed: parking_lot::Mutex<std::collections::HashMap<PatchKey, Option<std::sync::Arc<[Vec3]>>>>,
    /// Pair values the triple refinement asks for once per receiver (see [`memo`]).
    memo: Arc<memo::PairMemo>,
    /// What the triples' tolerances (Feps, Seps, Ceps) are multiplied by: above 1 for a first
    /// pass, whose solution only weighs the second's sources.
    triple_tolerance: f32,
    /// Lambertian receivers gather by ray links (see [`RefineContext::ray_linked`]): cluster and
    /// near links into them would carry nothing.
    ray_linked: bool,
}

/// Links between checks of the process's heap against its budget.
const PROCESS_CHECK_LINKS: usize = 4096;

/// Rays for the first visibility estimate of an input pair: more than deeper down, where a
/// fully visible or fully hidden parent passes its verdict on.
pub(super) const ROOT_VISIBILITY_RAYS: u32 = 64;

/// The weight of a source's radiance spread in a link's error: the spread stands for what the
/// form-factor estimate cannot see (the source's radiance varying over it, its hidden parts
/// dark, which a coarse link counts twice). 0.5 would be the strict bound of the average's
/// error; measured against the path tracer it left walls dark (docs/TUNING.md).
pub(super) const SPREAD_WEIGHT: f32 = 2.0;

/// The least form-factor error of a pair one of which straddles the other's plane: its disk
/// estimate looks from centre to centre and may read nothing of the half in front.
const STRADDLING_FORM_FACTOR_ERROR: f32 = 0.05;

/// How far past a plane, relative to its radius, a patch's corner must lie to count as on that
/// side: coplanar and touching patches, rounded, do not straddle.
const STRADDLE_MARGIN: f32 = 1e-3;

impl<'a> RefineContext<'a> {
    /// Prepare refinement of `scene`.
    pub fn new(
        scene: &'a Scene,
        tree: &'a ClusterTree,
        tracer: &'a Tracer,
        params: &SolverParams,
    ) -> RefineContext<'a> {
        let sampled = super::emitters::sampled_emitters(scene);
        let inputs: Vec<InputInfo> = scene
            .polygons
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let m = scene.material_of(p);
                let is_sampled = sampled.binary_search(&(i as u32)).is_ok();
                InputInfo {
                    root: PatchGeom::root(i as u32, p),
                    rho_d: scene.diffuse_of(p),
                    rho_s: m.specular,
                    alpha: m.exponent,
                    theta_bound: m.theta_bound,
                    emits: !p.emission.is_black(),
                    sampled_emission: if is_sampled { p.emission.max_channel() } else { 0.0 },
                }
            })
            .collect();
        let weights = radiance_weights(scene, tracer);
        RefineContext {
            scene,
            tree,
            tracer,
            aeps_abs: params.aeps_area(scene),
            params: params.clone(),
            weights,
            prior: None,
            importance: None,
            cluster_importance: Vec::new(),
            inputs,
            links: AtomicUsize::new(0),
            over_limit: AtomicBool::new(false),
            over_process: AtomicBool::new(false),
            progress: None,
            exposed: parking_lot::Mutex::new(std::collections::HashMap::new()),
            // An eighth of the job's memory: the links are admitted half of it.
            memo: Arc::new(memo::PairMemo::new(
                params.max_memory_mb.saturating_mul(1_000_000) / 8 / memo::ENTRY_BYTES,
            )),
            triple_tolerance: 1.0,
            ray_linked: Self::ray_linked(scene, params),
        }
    }

    /// True when every Lambertian receiver of `scene` gathers its indirect light by ray links
    /// (`solver::ray_links`) rather than through links: a scene past the all-pairs size, whose
    /// links would go through clusters, with `ray_links` on. Refinement then only links pairs
    /// of patches, which mesh the large polygons (and weigh a first pass); no cluster or near
    /// link is made.
    pub fn ray_linked(scene: &Scene, params: &SolverParams) -> bool {
        params.ray_links > 0 && scene.polygons.len() > cluster::ALL_PAIRS_INPUTS
    }

    /// Refine the triples through glossy reflectors to `factor` times the parameters'
    /// tolerances; the links between Lambertian ends keep theirs.
    pub fn with_triple_tolerance(mut self, factor: f32) -> RefineContext<'a> {
        self.triple_tolerance = factor;
        self
    }

    /// The tolerances every triple, with patch or cluster ends, is judged by.
    pub(super) fn triple_tolerances(&self) -> TripleTolerances {
        TripleTolerances::scaled(&self.params, self.triple_tolerance)
    }

    /// Stop the recursions as soon as `progress` is cancelled (every caller checks
    /// cancellation before it reports a limit).
    pub fn with_progress(mut self, progress: &'a dyn Progress) -> RefineContext<'a> {
        self.progress = Some(progress);
        self
    }

    /// Keep pair values in `earlier`'s table: they depend on the two patches and the seed only,
    /// so a second pass over the same scene finds those of the first's pairs there.
    pub fn sharing_pair_values_with(mut self, earlier: &RefineContext<'_>) -> RefineContext<'a> {
        self.memo = earlier.memo.clone();
        self
    }

    /// Weigh each link's and triple's error by its receiver's view importance.
    pub fn with_importance(mut self, importance: Option<&'a ViewImportance>) -> RefineContext<'a> {
        self.importance = importance;
        self.cluster_importance = match importance {
            Some(v) => {
                let tree = self.tree;
                let member: Vec<f32> = tree.order.iter().map(|&p| v.weight(PatchKey::root(p))).collect();
                tree.nodes
                    .iter()
                    .map(|c| {
                        member[c.first as usize..(c.first + c.count) as usize]
                            .iter()
                            .fold(0.0, |a, &b| f32::max(a, b))
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        self
    }

    /// How much an error in the radiance of receiver `key` can show in the image: 1 without a
    /// view importance.
    pub(super) fn receiver_importance(&self, key: PatchKey) -> f32 {
        self.importance.map_or(1.0, |v| v.weight(key))
    }

    /// [`RefineContext::receiver_importance`] of a receiving end, a cluster's being its
    /// members' largest.
    pub(super) fn end_importance(&self, e: End) -> f32 {
        match e {
            End::Patch(key) => self.receiver_importance(key),
            End::Cluster(c) => self.cluster_importance.get(c as usize).copied().unwrap_or(1.0),
        }
    }

    /// Weigh each source by its radiance in `first`, a solution of the same scene (the
    /// radiance of the finest patch of `first` containing it), instead of the ambient estimate:
    /// Hanrahan, Salzman and Aupperle's BF refinement with the solved B. A source much brighter
    /// than the ambient estimate (a floor under a lamp) then gets the links its light needs.
    pub fn with_prior(mut self, first: &'a PriorRadiance) -> RefineContext<'a> {
        self.prior = Some(first);
        self
    }

    /// The outgoing radiance (max channel) that weighs errors of light leaving `key`, and how
    /// much it varies over `key` in the first solution: linking the source whole takes its
    /// average, which is wrong by up to half that spread times the form factor (a ceiling whose
    /// middle a lamp hides is dark there and bright around it). The spread is zero below the
    /// first solution's elements, and without one.
    fn source_estimate(&self, key: PatchKey) -> (f32, f32) {
        let input = key.input as usize;
        match self.prior {
            Some(prior) => {
                let (b, spread) = prior.lookup(key);
                // The glossy part of the radiance is not in `b`: take its ambient estimate.
                (b + self.inputs[input].rho_s.max_channel() * self.weights.ambient, spread)
            }
            None => (self.weights.radiance[input], 0.0),
        }
    }

    /// [`RefineContext::source_estimate`] of light leaving `key` toward a Lambertian receiver:
    /// without a sampled emitter's emission, whose direct light is not linked.
    fn linked_estimate(&self, key: PatchKey) -> (f32, f32) {
        let (w, spread) = self.source_estimate(key);
        ((w - self.inputs[key.input as usize].sampled_emission).max(0.0), spread)
    }

    /// The estimate of light leaving `key` toward what `carrier` names.
    fn estimate_for(&self, key: PatchKey, carrier: Carrier) -> (f32, f32) {
        match carrier {
            Carrier::Lambertian => self.linked_estimate(key),
            Carrier::Glossy => self.source_estimate(key),
        }
    }

    /// The radiance weights of the inputs toward Lambertian receivers, as the view chooses its
    /// per-pixel links by them.
    fn linked_weights(&self) -> Vec<f32> {
        self.weights
            .radiance
            .iter()
            .zip(&self.inputs)
            .map(|(w, i)| (w - i.sampled_emission).max(0.0))
            .collect()
    }

    fn is_glossy(&self, input: u32) -> bool {
        self.inputs[input as usize].rho_s.max_channel() > 0.0
    }

    /// True when input `i` can ever send light toward what `carrier` names: it emits (a
    /// sampled emitter only toward glossy reflectors) or it reflects.
    fn can_send(&self, i: usize, carrier: Carrier) -> bool {
        let info = &self.inputs[i];
        let emits = info.emits && (carrier == Carrier::Glossy || info.sampled_emission <= 0.0);
        emits || info.rho_d.max_channel() > 0.0 || info.rho_s.max_channel() > 0.0
    }

    fn eps(&self) -> f32 {
        self.tracer.epsilon()
    }

    fn count_link(&self) -> bool {
        let n = self.links.fetch_add(1, Ordering::Relaxed) + 1;
        if n > self.params.max_triples || n > self.memory_links() {
            self.over_limit.store(true, Ordering::Relaxed);
            return false;
        }
        // The whole process, every few thousand links: other renders may hold the rest.
        if n.is_multiple_of(PROCESS_CHECK_LINKS) && crate::memory::over_budget().is_some() {
            self.over_process.store(true, Ordering::Relaxed);
            self.over_limit.store(true, Ordering::Relaxed);
            return false;
        }
        true
    }

    fn stopped(&self) -> bool {
        self.over_limit.load(Ordering::Relaxed) || self.progress.is_some_and(|p| p.cancelled())
    }

    /// Most links that fit in `max_memory_mb`: each is held once as it is made and once more
    /// when the per-pair lists are joined, so count it twice at the larger link size.
    fn memory_links(&self) -> usize {
        use std::mem::size_of;
        let largest = size_of::<TripleLink>()
            .max(size_of::<DiffuseLink>())
            .max(size_of::<ClusterLink>())
            .max(size_of::<NearLink>());
        self.params.max_memory_mb.saturating_mul(1_000_000) / (2 * largest)
    }

    /// The limit that stopped refinement: the process budget, the triple count or the memory
    /// bound.
    fn limit_error(&self) -> SolveError {
        if self.over_process.load(Ordering::Relaxed) {
            SolveError::ProcessMemory { limit: crate::memory::process_budget().unwrap_or(0) / 1_000_000 }
        } else if self.params.max_triples <= self.memory_links() {
            SolveError::Limit { what: "triples", limit: self.params.max_triples }
        } else {
            SolveError::Limit { what: "MB of link memory", limit: self.params.max_memory_mb }
        }
    }

    /// Refine the links of every Lambertian receiver through the cluster tree, and every
    /// triple family with a glossy reflector (toward every receiving polygon; the eye is refined
    /// with the view). A scene without an emitter has no light to carry: no links at all.
    pub fn refine_all(&self, progress: &dyn Progress) -> Result<Refined, SolveError> {
        if !self.scene.has_emitter() {
            return Ok(Refined { weights: self.linked_weights(), ..Refined::default() });
        }
        let diffuse = self.refine_links(&self.cluster_infos(Carrier::Lambertian), progress)?;
        let clusters = self.cluster_infos(Carrier::Glossy);
        let k = self.inputs.len();
        let glossy: Vec<usize> = (0..k).filter(|&j| self.is_glossy(j as u32)).collect();
        let done = AtomicUsize::new(0);
        let triples: Vec<Vec<TripleLink>> = if k <= cluster::ALL_PAIRS_INPUTS {
            // As for the Lambertian links: few inputs, every (reflector, receiver) pair.
            let pairs: Vec<(usize, usize)> = glossy
                .iter()
                .flat_map(|&j| (0..k).map(move |kk| (j, kk)))
                .filter(|&(j, kk)| j != kk && self.faces(j, kk) && self.receives(kk))
                .collect();
            let total = pairs.len().max(1) as f32;
            pairs
                .par_iter()
                .map(|&(j, kk)| {
                    if progress.cancelled() || self.stopped() {
                        return Vec::new();
                    }
                    let mut out = self.refine_triples_toward(j, Some(kk), None);
                    // Held until all pairs are done: without the growth's slack.
                    out.shrink_to_fit();
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress.report(Phase::Refine, 0.5 + 0.5 * d as f32 / total);
                    out
                })
                .collect()
        } else {
            let total = glossy.len().max(1) as f32;
            glossy
                .par_iter()
                .map(|&j| {
                    if progress.cancelled() || self.stopped() {
                        return Vec::new();
                    }
                    let mut out = self.refine_glossy_clustered(&clusters, j, None);
                    out.shrink_to_fit();
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress.report(Phase::Refine, 0.5 + 0.5 * d as f32 / total);
                    out
                })
                .collect()
        };
        if progress.cancelled() {
            return Err(SolveError::Cancelled);
        }
        if self.stopped() {
            return Err(self.limit_error());
        }
        Ok(Refined {
            diffuse: diffuse.patch,
            cluster: diffuse.cluster,
            near: diffuse.near,
            triples,
            sky: self.refine_sky(),
            weights: self.linked_weights(),
        })
    }

    /// Refine the triples through every glossy reflector toward the eye at `eye`.
    pub fn refine_eye(&self, eye: Vec3, progress: &dyn Progress) -> Result<Vec<TripleLink>, SolveError> {
        if !self.scene.has_emitter() {
            return Ok(Vec::new());
        }
        let reflectors: Vec<usize> = (0..self.inputs.len())
            .filter(|&j| {
                self.is_glossy(j as u32)
                    && self.inputs[j].root.normal.dot(eye - self.inputs[j].root.center) > 0.0
            })
            .collect();
        let clustered = self.inputs.len() > cluster::ALL_PAIRS_INPUTS;
        let clusters = if clustered { self.cluster_infos(Carrier::Glossy) } else { Vec::new() };
        let out: Vec<Vec<TripleLink>> = reflectors
            .par_iter()
            .map(|&j| {
                if progress.cancelled() || self.stopped() {
                    Vec::new()
                } else if clustered {
                    self.refine_glossy_clustered(&clusters, j, Some(eye))
                } else {
                    self.refine_triples_toward(j, None, Some(eye))
                }
            })
            .collect();
        if progress.cancelled() {
            return Err(SolveError::Cancelled);
        }
        if self.stopped() {
            return Err(self.limit_error());
        }
        Ok(super::concat(out))
    }

    /// True when input `a`'s front can send light to input `b`'s front.
    fn faces(&self, a: usize, b: usize) -> bool {
        let (pa, pb) = (&self.inputs[a].root, &self.inputs[b].root);
        in_front_of(pb, pa, self.eps()) && in_front_of(pa, pb, self.eps())
    }

    /// True when light reaching input `k` matters: it reflects.
    fn receives(&self, k: usize) -> bool {
        let info = &self.inputs[k];
        info.rho_d.max_channel() > 0.0 || info.rho_s.max_channel() > 0.0
    }

    /// Hanrahan-Salzman-Aupperle refinement of one source/receiver pair, with the disk estimate
    /// and `ΔF ∝ Fd²` of section 4.2.
    /// `scale` is the receiver's reflectance over the reference radiance: times the source's
    /// radiance it weighs the form-factor error.
    fn refine_diffuse(&self, i: &PatchGeom, j: &PatchGeom, vis: f32, scale: f32, out: &mut Vec<DiffuseLink>) {
        if self.stopped() {
            return;
        }
        let (radiance, spread) = self.linked_estimate(i.key);
        let w = scale * radiance;
        let straddles = self.straddles(i, j) || self.straddles(j, i);
        // The disk estimate looks from centre to centre, and sees too little of a pair whose
        // near ends are much closer than its centres: a long wall piece touching the receiver
        // at one end, or one end's centre behind the other's plane while much of it is in front
        // (a floor under a box standing on it sees the box's faces with Fd = 0). The receiver's
        // points see the source's polygon exactly, so the larger of the two stands for the
        // coupling; a straddling pair is uncertain by all of it.
        let ff = patch_form_factor(j, i).0;
        let fd = pair_disk_form_factor(i, j).max(ff);
        let df = if straddles { fd.max(STRADDLING_FORM_FACTOR_ERROR) } else { form_factor_error(fd, vis) };
        let err = (w * df + scale * fd * SPREAD_WEIGHT * spread) * self.receiver_importance(j.key);
        let side =
            if err < self.params.feps { Side::None } else { canonical_split(i, Some(j), self.aeps_abs) };
        match side {
            Side::None => {
                let ff = ff * vis;
                if ff > 0.0 && self.count_link() {
                    out.push(DiffuseLink { src: i.key, dst: j.key, ff, vis });
                }
            }
            Side::From => {
                for ci in i.children() {
                    if in_front_of(&ci, j, self.eps()) {
                        let v = self.child_visibility(vis, &ci, j);
                        if v > 0.0 {
                            self.refine_diffuse(&ci, j, v, scale, out);
                        }
                    }
                }
            }
            Side::To => {
                for cj in j.children() {
                    if in_front_of(&cj, i, self.eps()) {
                        let v = self.child_visibility(vis, i, &cj);
                        if v > 0.0 {
                            self.refine_diffuse(i, &cj, v, scale, out);
                        }
                    }
                }
            }
        }
    }

    /// True when `p` has corners clearly on both sides of `q`'s plane.
    fn straddles(&self, p: &PatchGeom, q: &PatchGeom) -> bool {
        let e = STRADDLE_MARGIN * p.radius.max(self.eps());
        let h = |c: &Vec3| q.normal.dot(*c - q.center);
        p.vertices().iter().any(|c| h(c) > e) && p.vertices().iter().any(|c| h(c) < -e)
    }

    /// Visibility is inherited down the hierarchy when the parent pair is fully visible or
    /// fully hidden (section 4.3), and re-estimated by ray casting when it is partial.
    fn child_visibility(&self, parent: f32, a: &PatchGeom, b: &PatchGeom) -> f32 {
        if parent <= 0.0 || parent >= 1.0 {
            parent
        } else {
            visibility(self.tracer, a, b, self.params.visibility_rays, self.params.seed)
        }
    }
}
