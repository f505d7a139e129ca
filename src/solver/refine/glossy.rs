//! Triples through a glossy reflector with clusters as source `i` or receiver `k`
//! (Christensen, Lischinski, Stollnitz and Salesin 1997, within the paper's three-point
//! framework): for each glossy input `j`, refinement starts at the triple (root cluster, `j`,
//! root cluster), or (root cluster, `j`, eye), and splits clusters until the appendix's error
//! estimates hold or both ends are input polygons, where `Refine(ij, jk)` of section 3.2 takes
//! over (`refine_triple`). The reflector stays a patch: it is split only by that patch
//! refinement, once its receiver is a patch, as its interaction tree requires.
//!
//! # The bound of a triple with a cluster end
//!
//! The cones of the appendix are taken from `j`'s bounding sphere to the cluster's bounding
//! sphere, so the `cos^α θm`, `sec θi` and `sec θr` intervals cover every member. For a source
//! cluster at gap `d` from `j`'s sphere, `F_ji ≤ min(A_i / (π d²), (ρ_i / (d + ρ_i))²)` (its
//! members summed, and the sphere holding them) stands for the disk estimate and
//! its error `ΔF` is that times `min(1, 2 (ρ_i + ρ_j) / |c_i - c_j|)`, as for a Lambertian
//! cluster link; an error of `L_jk` reaches a receiving cluster through at most
//! `A_j / (π d_k²)`. A cluster triple reads its source's intensity toward `j` along the
//! centroid direction, and the receiving cluster's members gather `L_jk` through the links of
//! the Lambertian refinement from `j`.

use std::collections::HashMap;
use std::f32::consts::PI;

use glam::Vec3;

use super::ends::{
    box_corners, can_face, child_end, cluster_form_factor_doubt, sphere_form_factor_bound, ClusterInfo,
    EndView,
};
use super::triples::FarGeom;
use super::{RefineContext, ROOT_VISIBILITY_RAYS};
use crate::brdf::{band_limited_exponent, glossy_lobe};
use crate::geometry::cone::sphere_cone;
use crate::geometry::form_factor::form_factor_disk;
use crate::geometry::{PatchGeom, PatchKey};
use crate::solver::estimate::{
    form_factor_error, in_front_of, lobe_bounds, patch_form_factor, splittable, visibility,
    visibility_to_point, Lobe, TripleVerdict,
};
use crate::solver::gather_cluster::Carrier;
use crate::solver::links::{End, TripleLink};

/// The far end of a triple in the cluster walk.
#[derive(Clone, Copy, Debug)]
enum Toward {
    End(End),
    Eye(Vec3),
}

/// The walk over `(i, k)` for one glossy reflector `j`.
struct GlossyWalk<'c, 'a> {
    ctx: &'c RefineContext<'a>,
    clusters: &'c [ClusterInfo],
    j: PatchGeom,
    /// Visibility from `j` to each receiving input polygon (the eye under `u32::MAX`), found
    /// once.
    vis_jk: HashMap<u32, f32>,
    /// Visibility between `j` and each source and receiving end a cluster triple names, found
    /// once (the same end recurs with many ends at the other side).
    vis_end: HashMap<(bool, End), f32>,
    /// Whether each small cluster has a member facing `j` ([`GlossyWalk::sees_j`]).
    seen: HashMap<u32, bool>,
}

/// Clusters of at most this many members are tested member by member for one facing `j`.
const MEMBER_TEST: u32 = 64;

impl RefineContext<'_> {
    /// Every triple through glossy input `j` toward every receiver, or toward `eye`, through the
    /// cluster tree.
    pub(super) fn refine_glossy_clustered(
        &self,
        clusters: &[ClusterInfo],
        j: usize,
        eye: Option<Vec3>,
    ) -> Vec<TripleLink> {
        let Some(root) = self.tree.root().map(child_end) else { return Vec::new() };
        let toward = match eye {
            Some(e) => Toward::Eye(e),
            None => Toward::End(root),
        };
        let mut walk = GlossyWalk {
            ctx: self,
            clusters,
            j: self.inputs[j].root,
            vis_jk: HashMap::new(),
            vis_end: HashMap::new(),
            seen: HashMap::new(),
        };
        let mut out = Vec::new();
        walk.run(root, toward, &mut out);
        out
    }
}

impl GlossyWalk<'_, '_> {
    fn run(&mut self, i: End, k: Toward, out: &mut Vec<TripleLink>) {
        if self.ctx.stopped() {
            return;
        }
        for (ci, ck) in self.step(i, k, out) {
            self.run(ci, ck, out);
        }
    }

    /// True when some corner of the box `(lo, hi)` lies in front of `j`'s plane.
    fn in_front(&self, lo: Vec3, hi: Vec3) -> bool {
        let eps = self.ctx.eps();
        box_corners(lo, hi).iter().any(|c| self.j.normal.dot(*c - self.j.center) > eps)
    }

    /// True when end `e` (viewed as `v`) may hold light for or from `j`: a member in front of
    /// `j`'s plane, with a normal that can face it, and not `j` itself. A cluster of at most
    /// [`MEMBER_TEST`] members is tested member by member (the rest of `j`'s own convex object
    /// lies behind its plane, though the box of it does not).
    fn sees_j(&mut self, e: End, v: &EndView) -> bool {
        if matches!(e, End::Patch(key) if key.input == self.j.key.input) || !self.in_front(v.lo, v.hi) {
            return false;
        }
        if !can_face(&v.normals, &sphere_cone(v.center, v.radius, self.j.center, self.j.radius)) {
            return false;
        }
        let End::Cluster(c) = e else { return true };
        if self.ctx.tree.nodes[c as usize].count > MEMBER_TEST {
            return true;
        }
        if let Some(&seen) = self.seen.get(&c) {
            return seen;
        }
        let (ctx, j, eps) = (self.ctx, &self.j, self.ctx.eps());
        let seen = ctx.tree.members(c).iter().any(|&m| {
            let pm = &ctx.inputs[m as usize].root;
            m != j.key.input && in_front_of(pm, j, eps) && in_front_of(j, pm, eps)
        });
        self.seen.insert(c, seen);
        seen
    }

    fn step(&mut self, i: End, k: Toward, out: &mut Vec<TripleLink>) -> Vec<(End, Toward)> {
        let ctx = self.ctx;
        let ji = self.j.key.input;
        let a = ctx.end_view(self.clusters, i, Carrier::Glossy);
        if !a.sends || !self.sees_j(i, &a) {
            return Vec::new();
        }
        let b = match k {
            Toward::End(e) => {
                let b = ctx.end_view(self.clusters, e, Carrier::Glossy);
                if b.rho <= 0.0 || !self.sees_j(e, &b) {
                    return Vec::new();
                }
                Some(b)
            }
            Toward::Eye(_) => None,
        };
        // A cluster holding the reflector surrounds it: no bound holds, split it.
        if let End::Cluster(c) = i {
            if ctx.tree.holds(c, ji) {
                return ctx.children(i).into_iter().map(|ci| (ci, k)).collect();
            }
        }
        if let Toward::End(End::Cluster(c)) = k {
            if ctx.tree.holds(c, ji) {
                return ctx.children(End::Cluster(c)).into_iter().map(|ck| (i, Toward::End(ck))).collect();
            }
        }
        match (i, k) {
            (End::Patch(ik), Toward::End(End::Patch(kk))) => self.patch_triple(ik, Some(kk), None, out),
            (End::Patch(ik), Toward::Eye(e)) => self.patch_triple(ik, None, Some(e), out),
            _ => return self.cluster_triple(i, k, &a, b.as_ref(), out),
        }
        Vec::new()
    }

    /// Both ends input polygons: `Refine(ij, jk)` of section 3.2.
    fn patch_triple(
        &mut self,
        i: PatchKey,
        k: Option<PatchKey>,
        eye: Option<Vec3>,
        out: &mut Vec<TripleLink>,
    ) {
        let ctx = self.ctx;
        let pj = self.j;
        let pi = ctx.patch_geom(i);
        let eps = ctx.eps();
        if !(in_front_of(&pi, &pj, eps) && in_front_of(&pj, &pi, eps)) {
            return;
        }
        let rays = ROOT_VISIBILITY_RAYS.max(ctx.params.visibility_rays);
        let (far, importance, key) = match (k, eye) {
            (Some(k), _) => {
                let pk = ctx.inputs[k.input as usize].root;
                if !(in_front_of(&pk, &pj, eps) && in_front_of(&pj, &pk, eps)) {
                    return;
                }
                let info = &ctx.inputs[k.input as usize];
                (FarGeom::Patch(pk), (info.rho_d + info.rho_s).max_channel().min(1.0), k.input)
            }
            (None, Some(e)) => (FarGeom::Eye(e), 1.0, u32::MAX),
            (None, None) => return,
        };
        let vis_jk = *self.vis_jk.entry(key).or_insert_with(|| match far {
            FarGeom::Patch(p) => visibility(ctx.tracer, &pj, &p, rays, ctx.params.seed),
            FarGeom::Eye(e) => visibility_to_point(ctx.tracer, &pj, e, rays, ctx.params.seed),
        });
        if vis_jk <= 0.0 {
            return;
        }
        let vis_ij = visibility(ctx.tracer, &pi, &pj, rays, ctx.params.seed);
        if vis_ij > 0.0 {
            ctx.refine_triple(&pi, &pj, far, (vis_ij, vis_jk), importance / ctx.weights.reference, out);
        }
    }

    /// A cluster at one end or both: link under the bounds, or split the cluster end of larger
    /// angular size seen from `j` (module docs).
    fn cluster_triple(
        &mut self,
        i: End,
        k: Toward,
        a: &EndView,
        b: Option<&EndView>,
        out: &mut Vec<TripleLink>,
    ) -> Vec<(End, Toward)> {
        let ctx = self.ctx;
        let j = self.j;
        let info = &ctx.inputs[j.key.input as usize];
        let lobe = Lobe { rho_s: info.rho_s.max_channel(), alpha: info.alpha, theta_bound: info.theta_bound };
        // A cluster may be split above Aeps; a patch source too (nothing else reads its
        // subdivision); a receiving patch only by the patch refinement.
        let may = |e: End| match e {
            End::Cluster(c) => ctx.tree.nodes[c as usize].area > ctx.aeps_abs,
            End::Patch(key) => splittable(&ctx.patch_geom(key), ctx.aeps_abs),
        };
        let dist_i = (a.center - j.center).length();
        let gap_i = dist_i - a.radius - j.radius;
        let (kc, kr) = match (k, b) {
            (Toward::End(_), Some(b)) => (b.center, b.radius),
            (Toward::Eye(e), _) => (e, 0.0),
            _ => return Vec::new(),
        };
        let dist_k = (kc - j.center).length();
        let gap_k = dist_k - kr - j.radius;
        let split_i = may(i).then_some(a.radius / dist_i.max(f32::MIN_POSITIVE));
        let split_k = match k {
            Toward::End(e @ End::Cluster(_)) if may(e) => Some(kr / dist_k.max(f32::MIN_POSITIVE)),
            _ => None,
        };
        let split_source = || ctx.children(i).into_iter().map(|ci| (ci, k)).collect::<Vec<_>>();
        let split_receiver = || match k {
            Toward::End(e) => ctx.children(e).into_iter().map(|ck| (i, Toward::End(ck))).collect(),
            Toward::Eye(_) => Vec::new(),
        };
        // SubdivS: the end of larger angular size; SubdivG prefers the source, the receiver
        // having no direct effect on geometric accuracy.
        let split_larger = |geometric_only: bool| -> Vec<(End, Toward)> {
            match (split_i, split_k) {
                (Some(si), Some(sk)) if sk > si && !geometric_only => split_receiver(),
                (Some(_), _) => split_source(),
                (None, Some(_)) => split_receiver(),
                (None, None) => Vec::new(),
            }
        };
        let can_split = split_i.is_some() || split_k.is_some();
        let overlaps = (gap_i <= 0.0 && matches!(i, End::Cluster(_))) || (gap_k <= 0.0 && b.is_some());
        if overlaps && can_split {
            return split_larger(false);
        }
        let (fd_ji, df) = match i {
            End::Patch(key) => {
                let pi = ctx.patch_geom(key);
                let fd = form_factor_disk(j.center, j.normal, pi.center, pi.normal, pi.area);
                let back = form_factor_disk(pi.center, pi.normal, j.center, j.normal, j.area);
                (fd, form_factor_error(fd.max(back), 1.0))
            }
            End::Cluster(_) => {
                let fd = sphere_form_factor_bound(a.area, a.radius, gap_i);
                (fd, fd * cluster_form_factor_doubt(a.radius + j.radius, dist_i.max(f32::MIN_POSITIVE)))
            }
        };
        let Some(est) = lobe_bounds(&j, (a.center, a.radius), (kc, kr), (fd_ji, df), lobe) else {
            return Vec::new();
        };
        let seen = match k {
            Toward::End(e) => ctx.end_importance(e),
            Toward::Eye(_) => 1.0,
        };
        let importance = b.map_or(1.0, |b| b.rho);
        let w = importance / ctx.weights.reference * a.weight * seen;
        let reach = match b {
            Some(_) => (j.area / (PI * gap_k.max(0.0).powi(2))).min(1.0),
            None => 1.0,
        };
        let (eg, es, ec) = (est.geometric * w * reach, est.reflection * w * reach, est.secant * w * reach);
        if let TripleVerdict::Split { reflection } = ctx.triple_tolerances().verdict((eg, es, ec)) {
            if can_split {
                return split_larger(!reflection);
            }
        }
        self.link(i, k, a, b, (fd_ji, est.gamma_m), out);
        Vec::new()
    }

    /// Record a triple with a cluster end: from a cluster source, `ρs S cos θj v / r²` times
    /// its intensity toward `j`; from a patch source, `R_kji = π F_ji S_kji v` as
    /// `link_triple` does. The lobe toward a receiving end is band limited to the half-vector
    /// cone of the triple (section 4.3) and capped by the energy bound of `link_triple`.
    fn link(
        &mut self,
        i: End,
        k: Toward,
        a: &EndView,
        b: Option<&EndView>,
        (fd_ji, gamma_m): (f32, f32),
        out: &mut Vec<TripleLink>,
    ) {
        let ctx = self.ctx;
        let j = self.j;
        let info = &ctx.inputs[j.key.input as usize];
        let rays = ctx.params.visibility_rays;
        let vis_ij = *self.vis_end.entry((true, i)).or_insert_with(|| match i {
            End::Patch(key) => visibility(ctx.tracer, &ctx.patch_geom(key), &j, rays, ctx.params.seed),
            End::Cluster(_) => ctx.end_visibility(i, End::Patch(j.key), rays).0,
        });
        if vis_ij <= 0.0 {
            return;
        }
        let (vis_jk, wr, alpha, f_jk) = match (k, b) {
            (Toward::Eye(e), _) => {
                (visibility_to_point(ctx.tracer, &j, e, rays, ctx.params.seed), e - j.center, info.alpha, 0.0)
            }
            (Toward::End(e), Some(b)) => {
                let f_jk = match e {
                    End::Patch(key) => {
                        let pk = ctx.inputs[key.input as usize].root;
                        form_factor_disk(j.center, j.normal, pk.center, pk.normal, pk.area)
                    }
                    End::Cluster(_) => (b.area
                        / (PI * (b.centroid - j.center).length_squared().max(f32::MIN_POSITIVE)))
                    .min(1.0),
                };
                let v = *self
                    .vis_end
                    .entry((false, e))
                    .or_insert_with(|| ctx.end_visibility(End::Patch(j.key), e, rays).0);
                (v, b.centroid - j.center, band_limited_exponent(info.alpha, gamma_m), f_jk)
            }
            _ => return,
        };
        if vis_jk <= 0.0 {
            return;
        }
        let d = j.center - a.centroid;
        let r2 = d.length_squared();
        if r2 <= 0.0 {
            return;
        }
        let dir = d / r2.sqrt();
        let wi = -dir;
        let wr = wr.normalize_or_zero();
        let mut s = glossy_lobe(j.normal, wi, wr, alpha, info.theta_bound);
        if b.is_some() {
            let room = (1.0 - info.rho_d.max_channel()).max(0.0);
            s = s.min(room / (PI * f_jk.max(fd_ji).max(1e-12) * info.rho_s.max_channel().max(1e-12)));
        }
        let r = match i {
            End::Cluster(_) => info.rho_s * (s * j.normal.dot(wi).max(0.0) * vis_ij / r2),
            End::Patch(key) => {
                let pi = ctx.patch_geom(key);
                info.rho_s * (PI * patch_form_factor(&j, &pi).0 * vis_ij * s)
            }
        };
        let carries = match k {
            Toward::End(_) => r.max_channel() > 0.0,
            Toward::Eye(_) => j.normal.dot(wi) > 0.0,
        };
        if carries && r.is_finite() && ctx.count_link() {
            let k = match k {
                Toward::End(e) => Some(e),
                Toward::Eye(_) => None,
            };
            out.push(TripleLink { src: i, j: j.key, k, dir, r, alpha, vis: vis_ij });
        }
    }
}
