//! Refinement (section 3.2): `refine` over patch pairs for Lambertian receivers and over
//! interaction pairs `(ij, jk)` for glossy reflectors, linking when the error estimates are
//! under their bounds and otherwise splitting the patch `SubdivS` / `SubdivG` choose.
//!
//! Refinement of each input pair (or input triple family) is independent and runs in parallel;
//! links name patches by [`PatchKey`], so no shared state is needed and the result does not
//! depend on the thread count.

use std::f32::consts::PI;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::estimate::{
    canonical_split, form_factor_error, in_front_of, pair_disk_form_factor, patch_form_factor, splittable,
    triple_estimate, visibility, visibility_to_point, Far, Side, Weights,
};
use super::links::{DiffuseLink, PriorRadiance, Refined, TripleLink};
use super::weights::radiance_weights;
use super::{Phase, Progress, SolveError, SolverParams};
use crate::brdf::{band_limited_exponent, glossy_lobe};
use crate::geometry::cluster::ClusterTree;
use crate::geometry::form_factor::form_factor_disk;
use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::rgb::Rgb;
use crate::sampling::{hash_words, Rng};
use crate::scene::Scene;

mod cluster;

/// Per-input-polygon facts the refinement reads often.
#[derive(Clone, Debug)]
struct InputInfo {
    root: PatchGeom,
    rho_d: Rgb,
    rho_s: Rgb,
    alpha: f32,
    theta_bound: f32,
    emits: bool,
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
    inputs: Vec<InputInfo>,
    links: AtomicUsize,
    over_limit: AtomicBool,
}

/// Rays for the first visibility estimate of an input pair: more than deeper down, where a
/// fully visible or fully hidden parent passes its verdict on.
pub(super) const ROOT_VISIBILITY_RAYS: u32 = 64;

impl<'a> RefineContext<'a> {
    /// Prepare refinement of `scene`.
    pub fn new(
        scene: &'a Scene,
        tree: &'a ClusterTree,
        tracer: &'a Tracer,
        params: &SolverParams,
    ) -> RefineContext<'a> {
        let inputs: Vec<InputInfo> = scene
            .polygons
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let m = scene.material_of(p);
                InputInfo {
                    root: PatchGeom::root(i as u32, p),
                    rho_d: m.diffuse,
                    rho_s: m.specular,
                    alpha: m.exponent,
                    theta_bound: m.theta_bound,
                    emits: !p.emission.is_black(),
                }
            })
            .collect();
        let weights = radiance_weights(scene);
        RefineContext {
            scene,
            tree,
            tracer,
            aeps_abs: params.aeps_area(scene),
            params: params.clone(),
            weights,
            prior: None,
            inputs,
            links: AtomicUsize::new(0),
            over_limit: AtomicBool::new(false),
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

    fn is_glossy(&self, input: u32) -> bool {
        self.inputs[input as usize].rho_s.max_channel() > 0.0
    }

    /// True when input `i` can ever send light: it emits or it reflects.
    fn can_send(&self, i: usize) -> bool {
        let info = &self.inputs[i];
        info.emits || info.rho_d.max_channel() > 0.0 || info.rho_s.max_channel() > 0.0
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
        true
    }

    fn stopped(&self) -> bool {
        self.over_limit.load(Ordering::Relaxed)
    }

    /// Most links that fit in `max_memory_mb`: each is held once as it is made and once more
    /// when the per-pair lists are joined, so count it twice at the larger link size.
    fn memory_links(&self) -> usize {
        let per_link = 2 * std::mem::size_of::<TripleLink>().max(std::mem::size_of::<DiffuseLink>());
        self.params.max_memory_mb.saturating_mul(1_000_000) / per_link
    }

    /// The limit that stopped refinement: the triple count or the memory bound.
    fn limit_error(&self) -> SolveError {
        if self.params.max_triples <= self.memory_links() {
            SolveError::Limit { what: "triples", limit: self.params.max_triples }
        } else {
            SolveError::Limit { what: "MB of link memory", limit: self.params.max_memory_mb }
        }
    }

    /// Refine the links of every Lambertian receiver through the cluster tree, and every
    /// triple family with a glossy reflector (toward every receiving polygon; the eye is refined
    /// with the view). A scene without an emitter has no light to carry: no links at all.
    pub fn refine_all(&self, progress: &dyn Progress) -> Result<Refined, SolveError> {
        if !self.inputs.iter().any(|i| i.emits) {
            return Ok(Refined::default());
        }
        let diffuse = self.refine_links(progress)?;
        let k = self.inputs.len();
        let glossy_pairs: Vec<(usize, usize)> = (0..k)
            .filter(|&j| self.is_glossy(j as u32))
            .flat_map(|j| (0..k).map(move |kk| (j, kk)))
            .filter(|&(j, kk)| j != kk && self.faces(j, kk) && self.receives(kk))
            .collect();
        let total = glossy_pairs.len().max(1) as f32;
        let done = AtomicUsize::new(0);
        let tick = || {
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress.report(Phase::Refine, 0.5 + 0.5 * d as f32 / total);
        };
        let triples: Vec<Vec<TripleLink>> = glossy_pairs
            .par_iter()
            .map(|&(j, kk)| {
                if progress.cancelled() || self.stopped() {
                    return Vec::new();
                }
                let out = self.refine_triples_toward(j, Some(kk), None);
                tick();
                out
            })
            .collect();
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
            triples: triples.into_iter().flatten().collect(),
        })
    }

    /// Refine the triples through every glossy reflector toward the eye at `eye`.
    pub fn refine_eye(&self, eye: Vec3, progress: &dyn Progress) -> Result<Vec<TripleLink>, SolveError> {
        let reflectors: Vec<usize> = (0..self.inputs.len())
            .filter(|&j| {
                self.is_glossy(j as u32)
                    && self.inputs[j].root.normal.dot(eye - self.inputs[j].root.center) > 0.0
            })
            .collect();
        let out: Vec<Vec<TripleLink>> = reflectors
            .par_iter()
            .map(|&j| {
                if progress.cancelled() || self.stopped() {
                    Vec::new()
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
        Ok(out.into_iter().flatten().collect())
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
        let (radiance, spread) = self.source_estimate(i.key);
        let w = scale * radiance;
        let straddles = self.straddles(i, j) || self.straddles(j, i);
        // The disk estimate looks from centre to centre, and one end's centre may lie behind the
        // other's plane while much of it is in front (a floor under a box standing on it sees
        // the box's faces with Fd = 0): a straddling pair takes its form factor from the
        // receiver's points, and is uncertain by all of it.
        let fd = pair_disk_form_factor(i, j);
        let fd = if straddles { fd.max(patch_form_factor(j, i).0) } else { fd };
        let df = if straddles { fd.max(0.05) } else { form_factor_error(fd, vis) };
        // The spread term stands for what the form-factor estimate cannot see: the source's
        // radiance varying over it, and hidden parts of it being dark (a coarse link then counts
        // the darkness twice, in the average and in the visible fraction). Its weight was set on
        // the Cornell box against the path tracer (README, Accuracy): 0.5, the strict bound of
        // the average's error, left walls 3% dark; 2 takes them within 1%.
        let err = w * df + scale * fd * 2.0 * spread;
        let side =
            if err < self.params.feps { Side::None } else { canonical_split(i, Some(j), self.aeps_abs) };
        match side {
            Side::None => {
                let ff = patch_form_factor(j, i).0 * vis;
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
        let e = 1e-3 * p.radius.max(self.eps());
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

    fn child_visibility_far(&self, parent: f32, j: &PatchGeom, k: FarGeom) -> f32 {
        if parent <= 0.0 || parent >= 1.0 {
            return parent;
        }
        match k {
            FarGeom::Patch(p) => {
                visibility(self.tracer, j, &p, self.params.visibility_rays, self.params.seed)
            }
            FarGeom::Eye(e) => {
                visibility_to_point(self.tracer, j, e, self.params.visibility_rays, self.params.seed)
            }
        }
    }

    /// Refine all triples `(I, J, K)` for reflector input `j` toward input `k` (or the eye).
    fn refine_triples_toward(&self, j: usize, k: Option<usize>, eye: Option<Vec3>) -> Vec<TripleLink> {
        let pj = self.inputs[j].root;
        let far = match (k, eye) {
            (Some(k), _) => FarGeom::Patch(self.inputs[k].root),
            (None, Some(e)) => FarGeom::Eye(e),
            (None, None) => return Vec::new(),
        };
        let rays = ROOT_VISIBILITY_RAYS.max(self.params.visibility_rays);
        let vis_jk = match far {
            FarGeom::Patch(p) => visibility(self.tracer, &pj, &p, rays, self.params.seed),
            FarGeom::Eye(e) => visibility_to_point(self.tracer, &pj, e, rays, self.params.seed),
        };
        let mut out = Vec::new();
        if vis_jk <= 0.0 {
            return out;
        }
        let importance = match far {
            FarGeom::Patch(_) => {
                let info = &self.inputs[k.unwrap_or(0)];
                (info.rho_d + info.rho_s).max_channel().min(1.0)
            }
            FarGeom::Eye(_) => 1.0,
        };
        for i in 0..self.inputs.len() {
            if i == j || Some(i) == k || !self.can_send(i) || !self.faces(i, j) {
                continue;
            }
            let pi = self.inputs[i].root;
            let vis_ij = visibility(self.tracer, &pi, &pj, rays, self.params.seed);
            if vis_ij <= 0.0 {
                continue;
            }
            let scale = importance / self.weights.reference;
            self.refine_triple(&pi, &pj, far, vis_ij, vis_jk, scale, &mut out);
        }
        out
    }

    /// `Refine(ij, jk, Feps, Seps, Aeps)` of section 3.2; `scale` times the source's radiance
    /// weighs the errors.
    #[allow(clippy::too_many_arguments)]
    fn refine_triple(
        &self,
        i: &PatchGeom,
        j: &PatchGeom,
        k: FarGeom,
        vis_ij: f32,
        vis_jk: f32,
        scale: f32,
        out: &mut Vec<TripleLink>,
    ) {
        if self.stopped() {
            return;
        }
        let w = scale * self.source_estimate(i.key).0;
        let info = &self.inputs[j.key.input as usize];
        let far = k.as_far();
        let Some(est) =
            triple_estimate(i, j, far, info.rho_s.max_channel(), info.alpha, info.theta_bound, vis_ij)
        else {
            return;
        };
        // An error in L_jk reaches a receiving patch k only through its form factor to j
        // (ΔB_k = ρ_k F_kj ΔL_jk); the eye sees L_jk directly.
        // Taken at the largest of k's centre and corners: from the centre alone a receiver whose
        // centre lies behind the reflector's plane (the floor round a slab standing on it) reads
        // zero, and every error of the triple with it, so it was never refined.
        let reach = match k {
            FarGeom::Patch(pk) => std::iter::once(pk.center)
                .chain(pk.vertices().iter().map(|&c| pk.center + 0.999 * (c - pk.center)))
                .map(|x| form_factor_disk(x, pk.normal, j.center, j.normal, j.area))
                .fold(1e-6f32, f32::max),
            FarGeom::Eye(_) => 1.0,
        };
        let (mut eg, es, ec) =
            (est.geometric * w * reach, est.reflection * w * reach, est.secant * w * reach);
        // A source straddling the reflector's plane (or the reflector the source's) is only
        // partly in front: the centre-based estimates can read zero while half of it shines.
        // Split it until it is clear of the plane, as the Lambertian refinement does.
        // Along the line where they cross the pieces keep straddling, so this stops 16 Aeps
        // short of the finest level: a few pieces' worth of light rather than a line of them.
        // The same holds for a receiver straddling the reflector's plane (the floor a glossy
        // slab stands on): with its centre behind the slab the triple reads zero, and the light
        // the slab throws on the floor in front of it was lost.
        let coarse = 16.0 * self.aeps_abs;
        let k_straddles = match k {
            FarGeom::Patch(pk) => pk.area > coarse && self.straddles(&pk, j),
            FarGeom::Eye(_) => false,
        };
        if (i.area > coarse && self.straddles(i, j))
            || (j.area > coarse && self.straddles(j, i))
            || k_straddles
        {
            eg = eg.max(self.params.feps);
        }
        if eg < self.params.feps && es < self.params.seps && ec < self.params.ceps {
            // Toward a patch the stored S stands for the lobe's average over the triple's cones:
            // band limit it to the half-vector cone so a lobe narrower than the receiver is not
            // read as zero between the centres (toward the eye the view integrates per pixel).
            let alpha = match k {
                FarGeom::Patch(_) => band_limited_exponent(info.alpha, est.gamma_m),
                FarGeom::Eye(_) => info.alpha,
            };
            self.link_triple(i, j, k, vis_ij, alpha, out);
            return;
        }
        // The secant errors are errors of reflection too: SubdivS handles both.
        let reflection_limited = es >= self.params.seps || ec >= self.params.ceps;
        let k_geom = k.patch();
        let ij_node = self.is_glossy(i.key.input);
        let cij = canonical_split(i, Some(j), self.aeps_abs);
        let cjk = canonical_split(j, k_geom.as_ref(), self.aeps_abs);
        let can_i = if ij_node { cij == Side::From } else { splittable(i, self.aeps_abs) };
        let can_j = cjk == Side::From && (!ij_node || cij == Side::To);
        let can_k = cjk == Side::To;
        let k_area = k_geom.map_or(0.0, |p| p.area);
        let choice = if can_j && (!can_i || j.area >= i.area) && (!can_k || j.area >= k_area) {
            Split::J
        } else if can_i && can_k {
            // SubdivS: the outside patch of larger form factor relative to j; SubdivG prefers i,
            // as k has no direct effect on geometric accuracy.
            if !reflection_limited || est.fd_ji >= est.fd_jk {
                Split::I
            } else {
                Split::K
            }
        } else if can_i {
            Split::I
        } else if can_k {
            Split::K
        } else if can_j {
            Split::J
        } else {
            Split::None
        };
        match choice {
            Split::None => {
                // Subdivision stopped by Aeps: band limit the lobe to the cone it must cover.
                let alpha = if reflection_limited {
                    band_limited_exponent(info.alpha, est.gamma_m)
                } else {
                    info.alpha
                };
                self.link_triple(i, j, k, vis_ij, alpha, out);
            }
            Split::I => {
                let tasks: Vec<TripleTask> = i
                    .children()
                    .into_iter()
                    .filter(|ci| in_front_of(ci, j, self.eps()))
                    .map(|ci| (ci, *j, k, self.child_visibility(vis_ij, &ci, j), vis_jk))
                    .collect();
                self.run_triples(tasks, scale, out);
            }
            Split::K => {
                let FarGeom::Patch(pk) = k else { return };
                let tasks: Vec<TripleTask> = pk
                    .children()
                    .into_iter()
                    .filter(|ck| in_front_of(ck, j, self.eps()))
                    .map(|ck| {
                        (
                            *i,
                            *j,
                            FarGeom::Patch(ck),
                            vis_ij,
                            self.child_visibility_far(vis_jk, j, FarGeom::Patch(ck)),
                        )
                    })
                    .collect();
                self.run_triples(tasks, scale, out);
            }
            Split::J => {
                let tasks: Vec<TripleTask> = j
                    .children()
                    .into_iter()
                    .filter(|cj| in_front_of(i, cj, self.eps()))
                    .map(|cj| {
                        let vij = self.child_visibility(vis_ij, i, &cj);
                        let vjk = if vij > 0.0 { self.child_visibility_far(vis_jk, &cj, k) } else { 0.0 };
                        (*i, cj, k, vij, vjk)
                    })
                    .collect();
                self.run_triples(tasks, scale, out);
            }
        }
    }

    /// Refine the children of a split: in parallel near the top of the recursion (a single
    /// input triple, such as a lamp over a glossy square, would otherwise run on one core),
    /// appending their links in child order so the result does not depend on the thread count.
    fn run_triples(&self, tasks: Vec<TripleTask>, scale: f32, out: &mut Vec<TripleLink>) {
        let tasks: Vec<TripleTask> = tasks.into_iter().filter(|t| t.3 > 0.0 && t.4 > 0.0).collect();
        let shallow = tasks.first().is_some_and(|t| {
            let kd = match t.2 {
                FarGeom::Patch(p) => p.key.depth,
                FarGeom::Eye(_) => 0,
            };
            u32::from(t.0.key.depth) + u32::from(t.1.key.depth) + u32::from(kd) <= PARALLEL_DEPTH
        });
        if shallow {
            let parts: Vec<Vec<TripleLink>> = tasks
                .par_iter()
                .map(|(ci, cj, ck, vij, vjk)| {
                    let mut part = Vec::new();
                    self.refine_triple(ci, cj, *ck, *vij, *vjk, scale, &mut part);
                    part
                })
                .collect();
            out.extend(parts.into_iter().flatten());
        } else {
            for (ci, cj, ck, vij, vjk) in tasks {
                self.refine_triple(&ci, &cj, ck, vij, vjk, scale, out);
            }
        }
    }

    /// `Link(ij, jk)`: record `R_kji = π F_ji S_kji` with `S` the glossy lobe at the patch
    /// centres (section 2.3) and `F_ji` exact at `j`'s centre times the visible fraction.
    fn link_triple(
        &self,
        i: &PatchGeom,
        j: &PatchGeom,
        k: FarGeom,
        vis: f32,
        alpha: f32,
        out: &mut Vec<TripleLink>,
    ) {
        let info = &self.inputs[j.key.input as usize];
        // Toward the eye the view re-evaluates every link per pixel, so the cheap disk estimate
        // suffices for the stored value; toward a patch the gather uses it as it is.
        let f = match k {
            FarGeom::Patch(_) => patch_form_factor(j, i).0,
            FarGeom::Eye(_) => match form_factor_disk(j.center, j.normal, i.center, i.normal, i.area) {
                // The centres do not face each other (a pair stopped by Aeps while straddling):
                // the clipped polygon form factor says whether any part does.
                fd if fd > 0.0 => fd,
                _ => patch_form_factor(j, i).0,
            },
        } * vis;
        let (kc, _) = k.as_far().sphere();
        let wi = (i.center - j.center).normalize_or_zero();
        let wr = (kc - j.center).normalize_or_zero();
        let mut s = match k {
            FarGeom::Patch(pk) if alpha < info.alpha => mean_lobe(i, j, &pk, info, self.params.seed),
            _ => glossy_lobe(j.normal, wi, wr, alpha, info.theta_bound),
        };
        if let FarGeom::Patch(pk) = k {
            // Energy (section 2.2, property 1): the light j reflects into any one receiver is at
            // most its albedo, π F_jk ρs·S̄ ≤ 1 - ρd, and by reciprocity the same holds summed over
            // the sources. Where the patches are too coarse for the lobe the centre value S can
            // break that by orders of magnitude and make the iteration diverge: bound it.
            let f_jk = form_factor_disk(j.center, j.normal, pk.center, pk.normal, pk.area);
            let f_ji = form_factor_disk(j.center, j.normal, i.center, i.normal, i.area);
            let room = (1.0 - info.rho_d.max_channel()).max(0.0);
            let cap = room / (PI * f_jk.max(f_ji).max(1e-12) * info.rho_s.max_channel().max(1e-12));
            s = s.min(cap);
        }
        let r = info.rho_s * (PI * f * s);
        // Toward the eye the lobe at the centres says little (the view integrates it per pixel
        // over the source), so a link that carries any form factor is kept.
        let carries = match k {
            FarGeom::Patch(_) => r.max_channel() > 0.0,
            FarGeom::Eye(_) => f > 0.0,
        };
        if carries && r.is_finite() && self.count_link() {
            out.push(TripleLink { src: i.key, j: j.key, k: k.key(), r, alpha, vis });
        }
    }
}

/// Points per side of the quadrature of [`mean_lobe`] on the reflector and on the receiver.
const LOBE_QUADRATURE_SIDE: u32 = 2;

/// The lobe `S_kji` of a triple toward a patch whose lobe the pair cannot resolve, as its mean
/// over stratified points of `j` and of `k` (with `i` at its centre), blurred only by the
/// source's angular size and the quadrature's spacing. Band limiting the lobe to the whole
/// half-vector cone instead, as section 4.3 does, spreads a sharp lobe over every receiver the
/// cone holds when the pair is near (a glossy slab and the floor it stands on: α = 500 becomes
/// about 10) and throws the light beyond them; the mean keeps it where the mirror sends it.
fn mean_lobe(i: &PatchGeom, j: &PatchGeom, k: &PatchGeom, info: &InputInfo, seed: u64) -> f32 {
    let ([j0, j1], [k0, k1]) = (j.key.words(), k.key.words());
    let mut rng = Rng::new(hash_words(&[seed, 0x10BE, j0, j1, k0, k1]));
    let side = LOBE_QUADRATURE_SIDE;
    let angle = |r: f32, d: f32| (r / d.max(1e-12)).min(1.0).asin();
    let source = angle(i.radius, (i.center - j.center).length());
    let spacing = angle((j.radius + k.radius) / side as f32, (k.center - j.center).length());
    let alpha = band_limited_exponent(info.alpha, 0.5 * source.max(spacing));
    let strata = |rng: &mut Rng, s: u32| {
        Vec2::new(
            ((s % side) as f32 + rng.next_f32()) / side as f32,
            ((s / side) as f32 + rng.next_f32()) / side as f32,
        )
    };
    let n = side * side;
    let mut sum = 0.0;
    for a in 0..n {
        let y = j.point(strata(&mut rng, a));
        let wi = (i.center - y).normalize_or_zero();
        for b in 0..n {
            let z = k.point(strata(&mut rng, b));
            sum += glossy_lobe(j.normal, wi, (z - y).normalize_or_zero(), alpha, info.theta_bound);
        }
    }
    sum / (n * n) as f32
}

/// One recursive call of the triple refinement: `(i, j, k, vis_ij, vis_jk)`.
type TripleTask = (PatchGeom, PatchGeom, FarGeom, f32, f32);

/// Summed quadtree depth of a triple down to which its children are refined in parallel.
const PARALLEL_DEPTH: u32 = 4;

#[derive(Clone, Copy, Debug)]
enum Split {
    I,
    J,
    K,
    None,
}

/// The far end of a triple, owned.
#[derive(Clone, Copy, Debug)]
enum FarGeom {
    Patch(PatchGeom),
    Eye(Vec3),
}

impl FarGeom {
    fn as_far(&self) -> Far<'_> {
        match self {
            FarGeom::Patch(p) => Far::Patch(p),
            FarGeom::Eye(e) => Far::Eye(*e),
        }
    }
    fn patch(&self) -> Option<PatchGeom> {
        match self {
            FarGeom::Patch(p) => Some(*p),
            FarGeom::Eye(_) => None,
        }
    }
    fn key(&self) -> Option<PatchKey> {
        self.patch().map(|p| p.key)
    }
}
