//! Refinement through the cluster tree for Lambertian receivers (Smits, Arvo and Greenberg
//! 1994; Sillion 1995): links start as the root cluster's link with itself and are split down
//! through clusters into input polygons, where the patch refinement of section 3.2 takes over
//! (`refine_diffuse`), so no cost is ever proportional to the k² input pairs.
//!
//! # The bound of a link with a cluster at either end
//!
//! For source `s` and receiver `r` with bounding spheres `(c_s, ρ_s)`, `(c_r, ρ_r)` at gap
//! `d = |c_r - c_s| - ρ_s - ρ_r > 0`, the form factor from any point of `r` to `s` is at most
//! `F_max = min(1, A_s / (π d²), ρ_s² / (|c_r - c_s| - ρ_r)²)`: every member at distance `d` or
//! more with both cosines at most 1, and nothing inside a sphere covers more of a point's
//! hemisphere than the sphere does. The link carries at most `T = w_s ρ_r F_max / L_ref` (the
//! radiance weights of the patch refinement: `w_s` the largest estimated radiance of a member of `s`, `ρ_r` the largest
//! Lambertian reflectance of a member of `r`). The cluster link evaluates the member cosines
//! exactly but distance and direction between the centroids, and one visible fraction for all
//! member pairs, so its error is bounded by
//!
//! `T · min(1, 2 (ρ_s + ρ_r) / |c_r - c_s|) + T · min(v, 1 - v) + 2 ρ_r F_max spread_s / L_ref`
//!
//! (the relative change of `1/r²` and of the direction across the spheres, the visible
//! fraction's uncertainty, and the spread of the source's radiance in a first solution), and the
//! link is made when that is under Feps. A patch end whose plane the other end's box straddles is
//! uncertain by all of `T`: the centroid direction says nothing of which part is in front.
//! Pairs are dropped at the highest level that proves they exchange no light: a source that
//! neither emits nor reflects, a receiver with no Lambertian reflectance, normal cones that face
//! away from the cone of directions between the spheres, a box wholly behind a patch's plane,
//! or a visible fraction of zero whose rays leave at most Feps unaccounted.
//!
//! # Resolution: Aeps, and below it
//!
//! A cluster of Aeps or less is, like a patch of Aeps or less, as fine as the solution resolves
//! its interreflection: it is not split, and its members share its links, each with its own
//! cosine. Two exceptions: against an emitting input larger than Aeps (a lamp) a cluster is split
//! down to its members, so that direct light and its shadows fall on each one; and a pair of
//! clusters below Aeps is split further while what it could carry, `T` with `F ≤ 1` where the
//! spheres meet, times the receiver's share of an Aeps element, `min(1, A_r / Aeps)`, passes
//! [`FINE_TOLERANCE`] Feps (the power a coarse element would misplace, so the extra links stay
//! bounded by the scene's area over Aeps, not by its polygons).
//!
//! # Near links
//!
//! Ends that cannot be split and whose spheres meet, or lie nearer than [`NEAR_REACH`], are not
//! linked between centroids: the receiver's mean form factor to the source is sampled by
//! cosine-distributed rays from its members, per normal bin of the receiving member
//! ([`NearLink`]), bounded by 1 and with visibility included. Each receiving member then gathers
//! `π L F` of its bin, `L` the source's mean radiance toward the light's mean direction.

use std::f32::consts::PI;
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::ends::{
    box_corners, can_face, child_end, cluster_form_factor_doubt, cosine_direction, sphere_form_factor_bound,
    ClusterInfo, EndView,
};
use super::{RefineContext, ROOT_VISIBILITY_RAYS, SPREAD_WEIGHT};
use crate::geometry::cluster::{Child, ClusterTree};
use crate::geometry::cone::{sphere_cone, Cone};
use crate::geometry::PatchKey;
use crate::sampling::{hash_words, Rng};
use crate::solver::estimate::{at_least, in_front_of, splittable, visibility};
use crate::solver::gather_cluster::Carrier;
use crate::solver::links::{normal_bin, ClusterLink, DiffuseLink, End, NearLink, NORMAL_BINS};
use crate::solver::{Phase, Progress, SolveError};

/// The distance along the ray from `o` in unit direction `w` at which it leaves the sphere
/// `(c, radius)`; `None` when it never meets it ahead.
fn ray_sphere_exit(o: Vec3, w: Vec3, c: Vec3, radius: f32) -> Option<f32> {
    let oc = c - o;
    let along = oc.dot(w);
    let d2 = oc.length_squared() - along * along;
    let r2 = radius * radius;
    if d2 > r2 {
        return None;
    }
    let t1 = along + (r2 - d2).sqrt();
    (t1 > 0.0).then_some(t1)
}

/// The links refinement makes for Lambertian receivers.
#[derive(Debug, Default)]
pub(super) struct DiffuseOut {
    pub patch: Vec<DiffuseLink>,
    pub cluster: Vec<ClusterLink>,
    pub near: Vec<NearLink>,
}

/// One step of the refinement: the links within a cluster, or a link between two ends.
#[derive(Clone, Copy, Debug)]
enum Task {
    Within(u32),
    Pair(End, End),
}

impl Task {
    fn is_patch_pair(&self) -> bool {
        matches!(self, Task::Pair(End::Patch(_), End::Patch(_)))
    }
}

/// Slots of the top of the recursion, expanded breadth first so that they run in parallel.
enum Slot {
    Done(DiffuseOut),
    Pending(Task),
}

/// Scenes of at most this many input polygons link every ordered pair of them, as without
/// clusters: `k²` is small there, and the patch refinement exact where clusters approximate.
pub(super) const ALL_PAIRS_INPUTS: usize = 128;

/// Tasks the top of the recursion is expanded into before they run in parallel.
const PARALLEL_TASKS: usize = 512;

/// `(ρ_s + ρ_r) / distance` from which a link between ends that cannot be split is sampled
/// rather than taken between centroids: at 0.5 the inverse square law changes across the pair
/// by a factor of 9.
const NEAR_REACH: f32 = 0.5;

/// How much more than Feps a link between clusters below Aeps may carry, in proportion to its
/// receiver's share of an Aeps element, before they are split: splitting sooner stops Aeps-sized
/// clusters averaging the light across grooves and fins, and 10 takes most of that gain for a
/// fraction of the time a tighter bound costs.
const FINE_TOLERANCE: f32 = 10.0;

/// Fewest member pairs a near link is sampled over.
const NEAR_SAMPLES: u32 = 16;

impl RefineContext<'_> {
    /// Refine the links of every Lambertian receiver, from the root cluster's link with itself.
    pub(super) fn refine_links(
        &self,
        clusters: &[ClusterInfo],
        progress: &dyn Progress,
    ) -> Result<DiffuseOut, SolveError> {
        let walk = Walk { ctx: self, tree: self.tree, clusters };
        let k = self.inputs.len();
        let mut slots = if k <= ALL_PAIRS_INPUTS {
            // Few inputs: every pair is cheap, and linked by the patch refinement alone, with no
            // cluster approximation at all.
            (0..k as u32)
                .flat_map(|j| (0..k as u32).map(move |i| (i, j)))
                .filter(|&(i, j)| i != j)
                .map(|(i, j)| {
                    Slot::Pending(Task::Pair(End::Patch(PatchKey::root(i)), End::Patch(PatchKey::root(j))))
                })
                .collect()
        } else {
            match self.tree.root() {
                Some(Child::Cluster(c)) => vec![Slot::Pending(Task::Within(c))],
                _ => Vec::new(),
            }
        };
        // Breadth first until there is enough to share among the threads. A pair of patches is
        // the whole patch refinement of that pair: it stays for the parallel part.
        let expandable = |s: &Slot| matches!(s, Slot::Pending(t) if !t.is_patch_pair());
        while slots.len() < PARALLEL_TASKS && slots.iter().any(expandable) {
            let mut next = Vec::with_capacity(slots.len() * 4);
            for slot in slots {
                match slot {
                    Slot::Pending(task) if !task.is_patch_pair() => {
                        let mut out = DiffuseOut::default();
                        let subs = walk.step(task, &mut out);
                        next.push(Slot::Done(out));
                        next.extend(subs.into_iter().map(Slot::Pending));
                    }
                    other => next.push(other),
                }
            }
            slots = next;
            if self.stopped() {
                break;
            }
        }
        let total = slots.len().max(1) as f32;
        let done = AtomicUsize::new(0);
        let parts: Vec<DiffuseOut> = slots
            .into_par_iter()
            .map(|slot| {
                let out = match slot {
                    Slot::Done(out) => out,
                    Slot::Pending(task) => {
                        let mut out = DiffuseOut::default();
                        walk.run(task, &mut out, progress);
                        out
                    }
                };
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress.report(Phase::Refine, 0.5 * d as f32 / total);
                out
            })
            .collect();
        if progress.cancelled() {
            return Err(SolveError::Cancelled);
        }
        if self.stopped() {
            return Err(self.limit_error());
        }
        let mut out = DiffuseOut {
            patch: Vec::with_capacity(parts.iter().map(|p| p.patch.len()).sum()),
            cluster: Vec::with_capacity(parts.iter().map(|p| p.cluster.len()).sum()),
            near: Vec::with_capacity(parts.iter().map(|p| p.near.len()).sum()),
        };
        for p in parts {
            out.patch.extend(p.patch);
            out.cluster.extend(p.cluster);
            out.near.extend(p.near);
        }
        Ok(out)
    }
}

/// The refinement walk over the cluster tree.
struct Walk<'c, 'a> {
    ctx: &'c RefineContext<'a>,
    tree: &'c ClusterTree,
    clusters: &'c [ClusterInfo],
}

impl Walk<'_, '_> {
    fn run(&self, task: Task, out: &mut DiffuseOut, progress: &dyn Progress) {
        if progress.cancelled() || self.ctx.stopped() {
            return;
        }
        for sub in self.step(task, out) {
            self.run(sub, out, progress);
        }
    }

    /// Do one task: make its links and return the tasks it splits into, in order.
    fn step(&self, task: Task, out: &mut DiffuseOut) -> Vec<Task> {
        match task {
            Task::Within(c) => {
                let ends = self.tree.nodes[c as usize].children.map(child_end);
                let mut subs = Vec::with_capacity(4);
                for ch in self.tree.nodes[c as usize].children {
                    if let Child::Cluster(d) = ch {
                        subs.push(Task::Within(d));
                    }
                }
                subs.push(Task::Pair(ends[0], ends[1]));
                subs.push(Task::Pair(ends[1], ends[0]));
                subs
            }
            Task::Pair(End::Patch(i), End::Patch(j)) => {
                self.patch_pair(i, j, &mut out.patch);
                Vec::new()
            }
            Task::Pair(s, r) => self.cluster_pair(s, r, out),
        }
    }

    /// Two patches: the patch refinement of section 3.2, from a visibility estimate of the pair.
    fn patch_pair(&self, i: PatchKey, j: PatchKey, out: &mut Vec<DiffuseLink>) {
        let ctx = self.ctx;
        if i.input == j.input || !ctx.can_send(i.input as usize, Carrier::Lambertian) {
            return;
        }
        let rho_d = ctx.inputs[j.input as usize].rho_d.max_channel();
        if rho_d <= 0.0 {
            return;
        }
        let (pi, pj) = (self.ctx.patch_geom(i), self.ctx.patch_geom(j));
        // Where every receiver gathers by its rays, a link carries nothing: it is made only to
        // mesh a polygon larger than Aeps, and neither of these is one.
        if ctx.ray_linked && !splittable(&pi, ctx.aeps_abs) && !splittable(&pj, ctx.aeps_abs) {
            return;
        }
        if !(in_front_of(&pj, &pi, ctx.eps()) && in_front_of(&pi, &pj, ctx.eps())) {
            return;
        }
        let rays = ROOT_VISIBILITY_RAYS.max(ctx.params.visibility_rays);
        let vis = visibility(ctx.tracer, &pi, &pj, rays, ctx.params.seed);
        if vis > 0.0 {
            ctx.refine_diffuse(&pi, &pj, vis, rho_d / ctx.weights.reference, out);
        }
    }

    /// A pair with a cluster at one end or both: cull, link, or split (module docs).
    fn cluster_pair(&self, s: End, r: End, out: &mut DiffuseOut) -> Vec<Task> {
        let ctx = self.ctx;
        let lambertian = Carrier::Lambertian;
        let (a, b) = (
            self.ctx.end_view(self.clusters, s, lambertian),
            self.ctx.end_view(self.clusters, r, lambertian),
        );
        if !a.sends || b.rho_d <= 0.0 {
            return Vec::new();
        }
        let dist = (b.center - a.center).length();
        let gap = dist - a.radius - b.radius;
        if gap > 0.0 {
            let dirs = sphere_cone(a.center, a.radius, b.center, b.radius);
            let back = Cone { axis: -dirs.axis, half_angle: dirs.half_angle };
            if !can_face(&a.normals, &dirs) || !can_face(&b.normals, &back) {
                return Vec::new();
            }
        }
        let eps = ctx.eps();
        // (in front, behind) of a patch end's plane, over the other end's box corners.
        let sides = |plane: Option<(Vec3, Vec3)>, other: &EndView| {
            plane.map(|(p, n)| {
                let h = box_corners(other.lo, other.hi).map(|c| n.dot(c - p));
                (h.iter().any(|&x| x > eps), h.iter().any(|&x| x < -eps))
            })
        };
        let (sa, sb) = (sides(a.plane, &b), sides(b.plane, &a));
        if sa.is_some_and(|(front, _)| !front) || sb.is_some_and(|(front, _)| !front) {
            return Vec::new();
        }
        let straddles = sa.is_some_and(|(f, back)| f && back) || sb.is_some_and(|(f, back)| f && back);
        let can_split = self.may_split(s, r) || self.may_split(r, s);
        if ctx.ray_linked && !can_split {
            // Nothing below meshes a polygon, and the receivers' rays carry the light.
            return Vec::new();
        }
        let scale = b.rho_d / ctx.weights.reference * ctx.end_importance(r);
        // Below Aeps, what a link could carry counts in proportion to the receiver's share of an
        // Aeps element (the power a coarse element would misplace), and the clusters of a pair
        // that could carry more than FINE_TOLERANCE Feps so are split further.
        if !can_split && (matches!(s, End::Cluster(_)) || matches!(r, End::Cluster(_))) {
            let f = if gap <= 0.0 { 1.0 } else { sphere_form_factor_bound(a.area, a.radius, gap) };
            let share = (b.area / ctx.aeps_abs).min(1.0);
            if a.weight * scale * f * share >= FINE_TOLERANCE * ctx.params.feps {
                return self.split_fine(s, r, &a, &b);
            }
        }
        if gap <= 0.0 {
            if can_split {
                return self.split(s, r, &a, &b);
            }
            if !ctx.ray_linked {
                self.near_link(s, r, &a, &mut out.near);
            }
            return Vec::new();
        }
        let f_max = sphere_form_factor_bound(a.area, a.radius, gap);
        let t = a.weight * scale * f_max;
        let reach = (a.radius + b.radius) / dist;
        let geometric = if straddles { 1.0 } else { cluster_form_factor_doubt(a.radius + b.radius, dist) };
        let err = t * geometric + scale * f_max * SPREAD_WEIGHT * a.spread;
        if err >= ctx.params.feps && can_split {
            return self.split(s, r, &a, &b);
        }
        if ctx.ray_linked {
            // The receiver's rays carry what this link would.
            return Vec::new();
        }
        if reach >= NEAR_REACH {
            // Unsplittable and near: the centroids say too little, so sample.
            self.near_link(s, r, &a, &mut out.near);
            return Vec::new();
        }
        let rays = ctx.params.visibility_rays;
        let (v, uncertain) = self.ctx.end_visibility(s, r, rays);
        let doubt = if uncertain { 0.5 } else { v.min(1.0 - v) };
        if err + t * doubt < ctx.params.feps || !can_split {
            let d = b.centroid - a.centroid;
            let d2 = d.length_squared();
            if v > 0.0 && d2 > 0.0 && ctx.count_link() {
                out.cluster.push(ClusterLink { src: s, dst: r, dir: d / d2.sqrt(), g: v / d2 });
            }
            return Vec::new();
        }
        // Hidden, as far as the rays tell, and the light they could have missed is under Feps.
        if v <= 0.0 && !uncertain && t / (rays as f32) < ctx.params.feps {
            return Vec::new();
        }
        self.split(s, r, &a, &b)
    }

    /// True when `e` may be split in its link with `other`: a patch of more than Aeps; a
    /// cluster of more than Aeps, or of any size against an emitting patch. A cluster of Aeps or
    /// less is, like such a patch, as fine as the solution resolves its interreflection: its
    /// members share its links, each with its own cosine. Direct light is resolved to the input
    /// polygons: an emitter's links reach every member, so shadows fall on each one.
    fn may_split(&self, e: End, other: End) -> bool {
        match e {
            End::Cluster(c) => {
                self.tree.nodes[c as usize].area > self.ctx.aeps_abs
                    || matches!(other, End::Patch(k) if self.ctx.inputs[k.input as usize].emits
                        && self.ctx.inputs[k.input as usize].sampled_emission <= 0.0)
            }
            End::Patch(key) => splittable(&self.ctx.patch_geom(key), self.ctx.aeps_abs),
        }
    }

    /// Link two ends too near for their centroids to stand for them (spheres overlapping, or
    /// nearer than [`NEAR_REACH`] allows) and too small to split. Cosine-distributed rays from
    /// area-sampled points of the receiver estimate, for the members of each normal bin, the
    /// mean form factor to the front of the source's members (the fraction of rays whose first
    /// hit is there: unbiased, visibility included, and bounded however near the members, where
    /// fins face each other across a narrow gap); the mean of those rays is the light's
    /// direction. Each member then receives `π L F` of its bin, at most the source's radiance
    /// times π, so no member gathers more than it can see, as the far form's single direction
    /// would make the members facing it do.
    fn near_link(&self, s: End, r: End, a: &EndView, out: &mut Vec<NearLink>) {
        let ctx = self.ctx;
        let n = ctx.params.visibility_rays.max(NEAR_SAMPLES);
        let ([s0, s1], [r0, r1]) = (self.ctx.words(s), self.ctx.words(r));
        let mut rng =
            Rng::new(hash_words(&[ctx.params.seed, crate::sampling::salt::NEAR_LINK, s0, s1, r0, r1]));
        let eps = ctx.eps();
        let (mut rays, mut hits, mut dir) = ([0u32; NORMAL_BINS], [0u32; NORMAL_BINS], Vec3::ZERO);
        for i in 0..n {
            let u = (i as f32 + rng.next_f32()) / n as f32;
            let (y, ny) = self.ctx.sample(r, u, Vec2::new(rng.next_f32(), rng.next_f32()));
            let bin = normal_bin(ny);
            rays[bin] += 1;
            let w = cosine_direction(ny, rng.next_f32(), rng.next_f32());
            // Only as far as the source's sphere reaches along the ray (what lies beyond it is
            // not the source), and not at all if the ray misses it.
            let Some(t1) = ray_sphere_exit(y, w, a.center, a.radius) else { continue };
            let Some(hit) = ctx.tracer.intersect_between(y + ny * eps, w, eps, t1 + eps) else { continue };
            if hit.front && self.ctx.holds(s, hit.polygon, hit.point) {
                hits[bin] += 1;
                dir -= w;
            }
        }
        let d = dir.normalize_or_zero();
        if d == Vec3::ZERO {
            return;
        }
        let ps = self.ctx.projected_area(s, d);
        if ps > 0.0 && ctx.count_link() {
            let f = std::array::from_fn(|b| if rays[b] == 0 { 0.0 } else { hits[b] as f32 / rays[b] as f32 });
            out.push(NearLink { src: s, dst: r, dir: d, g: PI / ps, f });
        }
    }

    /// Split the larger cluster end, below Aeps (see [`FINE_TOLERANCE`]).
    fn split_fine(&self, s: End, r: End, a: &EndView, b: &EndView) -> Vec<Task> {
        let (sc, rc) = (matches!(s, End::Cluster(_)), matches!(r, End::Cluster(_)));
        if sc && (!rc || at_least(a.radius, b.radius)) {
            self.ctx.children(s).into_iter().map(|c| Task::Pair(c, r)).collect()
        } else {
            self.ctx.children(r).into_iter().map(|c| Task::Pair(s, c)).collect()
        }
    }

    /// Split the larger end that may be split (a cluster always may; a patch above Aeps).
    fn split(&self, s: End, r: End, a: &EndView, b: &EndView) -> Vec<Task> {
        let split_source = self.may_split(s, r) && (!self.may_split(r, s) || at_least(a.radius, b.radius));
        if split_source {
            self.ctx.children(s).into_iter().map(|c| Task::Pair(c, r)).collect()
        } else if self.may_split(r, s) {
            self.ctx.children(r).into_iter().map(|c| Task::Pair(s, c)).collect()
        } else {
            Vec::new()
        }
    }
}
