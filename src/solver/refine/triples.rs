//! Refinement of triples through glossy reflectors (section 3.2, `Refine(ij, jk)`): the
//! appendix's error estimates from the bounding cones, `SubdivS` / `SubdivG` choosing the patch
//! to split, and `Link(ij, jk)` recording the area reflectance `R_kji`.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::memo::PairValue;
use super::{InputInfo, RefineContext, ROOT_VISIBILITY_RAYS};
use crate::brdf::{band_limited_exponent, glossy_lobe, HalfVectorLobe};
use crate::geometry::form_factor::form_factor_disk;
use crate::geometry::solid_angle::SphericalPolygon;
use crate::geometry::{PatchGeom, PatchKey};
use crate::sampling::{hash_words, Rng};
use crate::solver::estimate::{
    at_least, canonical_split, exposed_points, in_front_of, patch_form_factor, splittable, triple_estimate,
    visibility, visibility_from_points, visibility_to_point, Far, Side, EXPOSURE_POINTS,
};
use crate::solver::gather_cluster::Carrier;
use crate::solver::links::{End, TripleLink};

impl RefineContext<'_> {
    /// A child pair's visible fraction: the parent's when it is all or nothing, else estimated
    /// (once for every receiver the pair's triples are refined toward).
    fn child_pair_visibility(&self, parent: f32, a: &PatchGeom, b: &PatchGeom) -> f32 {
        if parent <= 0.0 || parent >= 1.0 {
            return parent;
        }
        self.memo.get_or(PairValue::Visibility, a.key, b.key, || {
            visibility(self.tracer, a, b, self.params.visibility_rays, self.params.seed)
        })
    }

    fn child_visibility_far(&self, parent: f32, j: &PatchGeom, k: FarGeom) -> f32 {
        if parent <= 0.0 || parent >= 1.0 {
            return parent;
        }
        match k {
            FarGeom::Patch(p) => self.child_pair_visibility(parent, j, &p),
            FarGeom::Eye(e) => {
                visibility_to_point(self.tracer, j, e, self.params.visibility_rays, self.params.seed)
            }
        }
    }

    /// Refine all triples `(I, J, K)` for reflector input `j` toward input `k` (or the eye).
    pub(super) fn refine_triples_toward(
        &self,
        j: usize,
        k: Option<usize>,
        eye: Option<Vec3>,
    ) -> Vec<TripleLink> {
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
            // `i` may be `k` itself: a wall standing on a glossy floor sees its own mirror image.
            if i == j || !self.can_send(i, Carrier::Glossy) || !self.faces(i, j) {
                continue;
            }
            let pi = self.inputs[i].root;
            let vis_ij = self.memo.get_or(PairValue::RootVisibility, pi.key, pj.key, || {
                visibility(self.tracer, &pi, &pj, rays, self.params.seed)
            });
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
    pub(super) fn refine_triple(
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
        // the slab throws on the floor in front of it was lost. And for a reflector straddling
        // the receiver's plane (a glossy floor running on under a box): linked with the box's
        // face while coarse, its centre's narrow lobe read little of what its part in front of
        // the face reflects, and the face came out 10-15% dark. That one is split to 4 Aeps: the
        // pieces along the contact line light the receiver's foot, which at 16 Aeps caught a
        // third to a half of its light.
        let t = self.triple_tolerance;
        let (feps, seps, ceps) = (t * self.params.feps, t * self.params.seps, t * self.params.ceps);
        let coarse = 16.0 * self.aeps_abs;
        let k_straddles = match k {
            FarGeom::Patch(pk) => {
                (pk.area > coarse && self.straddles(&pk, j))
                    || (j.area > 4.0 * self.aeps_abs && self.straddles(j, &pk))
            }
            FarGeom::Eye(_) => false,
        };
        if (i.area > coarse && self.straddles(i, j))
            || (j.area > coarse && self.straddles(j, i))
            || k_straddles
        {
            eg = eg.max(feps);
        }
        if eg < feps && es < seps && ec < ceps {
            // Toward a patch the stored S stands for the lobe's average over the triple's cones:
            // band limit it to the half-vector cone so a lobe narrower than the receiver is not
            // read as zero between the centres (toward the eye the view integrates per pixel).
            let alpha = match k {
                FarGeom::Patch(_) => band_limited_exponent(info.alpha, est.gamma_m),
                FarGeom::Eye(_) => info.alpha,
            };
            let share = est.peak * w * reach / seps;
            self.link_triple(i, j, k, vis_ij, alpha, share, out);
            return;
        }
        // The secant errors are errors of reflection too: SubdivS handles both.
        let reflection_limited = es >= seps || ec >= ceps;
        let k_geom = k.patch();
        let ij_node = self.is_glossy(i.key.input);
        let cij = canonical_split(i, Some(j), self.aeps_abs);
        let cjk = canonical_split(j, k_geom.as_ref(), self.aeps_abs);
        let can_i = if ij_node { cij == Side::From } else { splittable(i, self.aeps_abs) };
        let can_j = cjk == Side::From && (!ij_node || cij == Side::To);
        let can_k = cjk == Side::To;
        let k_area = k_geom.map_or(0.0, |p| p.area);
        let choice = if can_j && (!can_i || at_least(j.area, i.area)) && (!can_k || at_least(j.area, k_area))
        {
            Split::J
        } else if can_i && can_k {
            // SubdivS: the outside patch of larger form factor relative to j; SubdivG prefers i,
            // as k has no direct effect on geometric accuracy.
            if !reflection_limited || at_least(est.fd_ji, est.fd_jk) {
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
                let share = est.peak * w * reach / seps;
                self.link_triple(i, j, k, vis_ij, alpha, share, out);
            }
            Split::I => {
                let tasks: Vec<TripleTask> = i
                    .children()
                    .into_iter()
                    .filter(|ci| in_front_of(ci, j, self.eps()))
                    .map(|ci| (ci, *j, k, self.child_pair_visibility(vis_ij, &ci, j), vis_jk))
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
                        let vij = self.child_pair_visibility(vis_ij, i, &cj);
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

    /// `patch_form_factor(j, i)`, once for every receiver `j`'s triples with `i` reach.
    fn pair_form_factor(&self, j: &PatchGeom, i: &PatchGeom) -> f32 {
        self.memo.get_or(PairValue::FormFactor, j.key, i.key, || patch_form_factor(j, i).0)
    }

    /// The visible fraction between source `i` and the exposed part of reflector `j`, when back
    /// faces enclose part of `j` (a glossy floor running on under a box). What `j` reflects
    /// toward a receiver then stands for its exposed part: the receiver's own link to `j`
    /// already counts the enclosed part as hidden, and a fraction over all of `j` here would
    /// count it twice. Kept per pair, as the other pair values (NaN: `j` is not partly enclosed).
    fn exposed_visibility(&self, j: &PatchGeom, i: &PatchGeom) -> Option<f32> {
        let v = self.memo.get_or(PairValue::ExposedVisibility, j.key, i.key, || {
            self.exposed_part_visibility(j, i).unwrap_or(f32::NAN)
        });
        (!v.is_nan()).then_some(v)
    }

    /// [`Self::exposed_visibility`] estimated, from `j`'s exposed points (found once per `j`).
    fn exposed_part_visibility(&self, j: &PatchGeom, i: &PatchGeom) -> Option<f32> {
        let known = self.exposed.lock().get(&j.key).cloned();
        let points = match known {
            Some(points) => points,
            None => {
                let found: Option<std::sync::Arc<[Vec3]>> =
                    exposed_points(self.tracer, j, EXPOSURE_POINTS, self.params.seed).map(Into::into);
                self.exposed.lock().insert(j.key, found.clone());
                found
            }
        }?;
        Some(visibility_from_points(
            self.tracer,
            j,
            &points,
            i,
            self.params.visibility_rays,
            self.params.seed,
        ))
    }

    /// `Link(ij, jk)`: record `R_kji = π F_ji S_kji` with `S` the glossy lobe at the patch
    /// centres (section 2.3) and `F_ji` exact at `j`'s centre times the visible fraction.
    /// `share` is the cones' bound on what the triple carries per unit `F_ji`, weighed as its
    /// errors are and over Seps: how many points a lobe mean reads.
    #[allow(clippy::too_many_arguments)]
    fn link_triple(
        &self,
        i: &PatchGeom,
        j: &PatchGeom,
        k: FarGeom,
        vis: f32,
        alpha: f32,
        share: f32,
        out: &mut Vec<TripleLink>,
    ) {
        let info = &self.inputs[j.key.input as usize];
        let vis = match k {
            FarGeom::Patch(_) if vis < 1.0 => self.exposed_visibility(j, i).unwrap_or(vis),
            _ => vis,
        };
        // Toward the eye the view re-evaluates every link per pixel, so the cheap disk estimate
        // suffices for the stored value; toward a patch the gather uses it as it is.
        let f = match k {
            FarGeom::Patch(_) => self.pair_form_factor(j, i),
            FarGeom::Eye(_) => match form_factor_disk(j.center, j.normal, i.center, i.normal, i.area) {
                // The centres do not face each other (a pair stopped by Aeps while straddling):
                // the clipped polygon form factor says whether any part does.
                fd if fd > 0.0 => fd,
                _ => self.pair_form_factor(j, i),
            },
        } * vis;
        let (kc, _) = k.as_far().sphere();
        let wi = (i.center - j.center).normalize_or_zero();
        let wr = (kc - j.center).normalize_or_zero();
        let share = share * f;
        let mut s = match k {
            FarGeom::Patch(pk) if alpha < info.alpha => {
                mean_lobe(i, j, &pk, info, self.params.seed, share, |ys| {
                    self.memo.get_or(PairValue::LobeProjection, j.key, pk.key, || {
                        lobe_projection(ys, j.normal, &pk)
                    })
                })
            }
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
            let dir = (j.center - i.center).normalize_or_zero();
            out.push(TripleLink {
                src: End::Patch(i.key),
                j: j.key,
                k: k.key().map(End::Patch),
                dir,
                r,
                alpha,
                vis,
            });
        }
    }
}

/// Points per side on the reflector for [`mean_lobe`], and samples of each strategy per point.
/// Where the lobe is narrow, where on `j` the light reflects decides where its footprint falls
/// on `k`: the points on `j` matter more than the directions at each, so many points of few
/// samples beat few points of many, in noise and in time.
const LOBE_POINT_SIDE: u32 = 4;
const LOBE_SAMPLES: u32 = 2;

/// The share of Seps, bound on what a triple can carry, from which its lobe mean reads all
/// `LOBE_POINT_SIDE²` points; from a sixteenth of it a quarter of them, below that one.
/// Samples in proportion to what a triple carries: most lobe means are of triples carrying a
/// small part of the light, so reading fewer points there saves much and loses little.
const FULL_SHARE: f32 = 2.0;

/// How near, in `i`'s bounding radii, [`mean_lobe`] draws directions over `i`'s solid angle.
const NEAR_RADII: f32 = 3.0;

/// The lobe `S_kji` of a triple toward a patch whose lobe the pair cannot resolve: the mean of
/// `fg` over the directions from `j` into `k`, weighted by their cosine,
/// `∫_k fg cos dω / ∫_k cos dω`, at stratified points of `j` lit by points of `i`. The
/// numerator combines, by the balance heuristic, directions sampled from the lobe itself (half
/// vectors from `cos^α θm`; those that miss `k`'s polygon count nothing) with points sampled on
/// `k`: the first finds a sharp lobe inside a large `k`, the second a broad lobe over a small one.
/// The denominator is `π` times the exact point-to-polygon form factor. So a triple carries what
/// the lobe sends into `k` whatever `α` and however near the patches are; a lobe blurred to the
/// pair's angular size instead sent a sharp lobe's light to every patch the blur reached in
/// proportion to its form factor, and near a contact line (a box on a glossy floor) the
/// adjacent face got it as from a diffuse reflector.
///
/// `projection` returns the denominator for the points on `j`: they depend on `j` and `k` only,
/// so the refinement keeps it once for every source of the pair.
fn mean_lobe(
    i: &PatchGeom,
    j: &PatchGeom,
    k: &PatchGeom,
    info: &InputInfo,
    seed: u64,
    share: f32,
    projection: impl FnOnce(&[Vec3]) -> f32,
) -> f32 {
    let subset = if share >= FULL_SHARE {
        LOBE_POINT_SIDE
    } else if share >= FULL_SHARE / 16.0 {
        LOBE_POINT_SIDE / 2
    } else {
        1
    };
    mean_lobe_sampled(i, j, k, info, seed, (LOBE_POINT_SIDE, LOBE_SAMPLES, subset), projection)
}

/// `π` times the summed point-to-polygon form factors to `k` from points `ys` of a reflector
/// with normal `n`.
fn lobe_projection(ys: &[Vec3], n: Vec3, k: &PatchGeom) -> f32 {
    use crate::geometry::form_factor::form_factor_point_polygon;
    ys.iter().map(|&y| PI * form_factor_point_polygon(y, n, k.vertices(), k.normal)).sum()
}

/// [`mean_lobe`] with `side²` points on `j` (of which `subset²` are read) and `nsamp` samples of
/// each strategy a point.
fn mean_lobe_sampled(
    i: &PatchGeom,
    j: &PatchGeom,
    k: &PatchGeom,
    info: &InputInfo,
    seed: u64,
    (side, nsamp, subset): (u32, u32, u32),
    projection: impl FnOnce(&[Vec3]) -> f32,
) -> f32 {
    let ([j0, j1], [k0, k1]) = (j.key.words(), k.key.words());
    // The points on `j` from a stream of their own: the same for every source of the pair.
    let mut at = Rng::new(hash_words(&[seed, 0x10BE, j0, j1, k0, k1]));
    let ys: Vec<Vec3> = (0..side * side)
        .map(|a| {
            j.point(Vec2::new(
                ((a % side) as f32 + at.next_f32()) / side as f32,
                ((a / side) as f32 + at.next_f32()) / side as f32,
            ))
        })
        .collect();
    // The directions from a stream of the whole triple's: the sources of a pair share the
    // points, not the draws at them.
    let [i0, i1] = i.key.words();
    let mut rng = Rng::new(hash_words(&[seed, 0x10BF, i0, i1, j0, j1, k0, k1]));
    let (alpha, theta_bound) = (info.alpha.max(0.0), info.theta_bound);
    let cb = theta_bound.cos().max(0.0);
    let n = j.normal;
    // A frame from the patch's own edge: the samples turn with the scene under a rigid motion.
    let t = (j.corners[1] - j.corners[0]).normalize_or_zero();
    let b = n.cross(t);
    let half = HalfVectorLobe::new(n, (t, b), alpha);
    // The density of direction `wo` toward point `z` of `k` when `k` is sampled by area.
    let area_pdf = |y: Vec3, z: Vec3, wo: Vec3| {
        let cz = -k.normal.dot(wo);
        if cz <= 0.0 {
            0.0
        } else {
            (z - y).length_squared() / (k.area.max(f32::MIN_POSITIVE) * cz)
        }
    };
    // A grid of `nsamp` strata over a patch's parameter square, at most 4 columns wide.
    let cols = nsamp.clamp(1, 4);
    let rows = (nsamp / cols).max(1);
    let stratum = |rng: &mut Rng, s: u32| {
        Vec2::new(
            ((s % cols) as f32 + rng.next_f32()) / cols as f32,
            ((s / cols % rows) as f32 + rng.next_f32()) / rows as f32,
        )
    };
    // A triple that can carry little reads its numerator at `subset²` of the points, one in
    // each block of a coarser grid (the denominator keeps all of them): its noise weighs in
    // the image only in proportion to what it carries.
    let sub = subset.clamp(1, side);
    let block = side / sub;
    let used: Vec<Vec3> = if sub == side {
        ys.clone()
    } else {
        (0..sub * sub)
            .map(|b| {
                let (bx, by) = (b % sub * block + rng.below(block), b / sub * block + rng.below(block));
                ys[(by * side + bx) as usize]
            })
            .collect()
    };
    let mut lobe = 0.0f32;
    let mut order: Vec<u32> = (0..nsamp).collect();
    for &y in &used {
        // Points of `i` weighed by the form-factor kernel cos θi cos θx / r², so that the mean
        // is over the light arriving from `i`, not over its area. Near `i` (a wall standing on
        // the reflector) points of its area crowd the `1/r²` into the few by the contact line,
        // and one of them could make a triple's lobe a hundred times its mean: there directions
        // are drawn over `i`'s solid angle instead, where the kernel is the bounded cos θi.
        let near = (i.center - y).length() < NEAR_RADII * i.radius;
        let seen = if near { SphericalPolygon::new(y, i.vertices()) } else { None };
        if near && seen.is_none() {
            continue;
        }
        // The strata of `k` in a fresh random order at each point: paired stratum for stratum
        // with those of `i`, a corner of `i` would only ever be weighed against the same corner
        // of `k`, and the mean would be over those pairs, not over both patches.
        rng.shuffle(&mut order);
        let (mut sum, mut kernel) = (0.0f32, 0.0f32);
        for s in 0..nsamp {
            let (wi, w) = match &seen {
                Some(sp) => {
                    let wi = sp.sample(stratum(&mut rng, s));
                    (wi, n.dot(wi))
                }
                None => {
                    let d = i.point(stratum(&mut rng, s)) - y;
                    let r2 = d.length_squared().max(f32::MIN_POSITIVE);
                    let wi = d / r2.sqrt();
                    (wi, n.dot(wi) * -i.normal.dot(wi) / r2)
                }
            };
            let (ci, cx) = (n.dot(wi), -i.normal.dot(wi));
            if ci <= 0.0 || cx <= 0.0 {
                continue;
            }
            kernel += w;
            if ci <= cb {
                continue;
            }
            // From the lobe.
            let u = Vec2::new(rng.next_f32(), rng.next_f32());
            if let Some((wo, f, pl)) = half.reflect_with_lobe(wi, u, cb) {
                if let Some(z) = meets(y, wo, k) {
                    let p = pl + area_pdf(y, z, wo);
                    if p > 0.0 {
                        sum += w * f / p;
                    }
                }
            }
            // From `k`'s area (where its front faces `y`).
            let z = k.point(stratum(&mut rng, order[s as usize]));
            let wo = (z - y).normalize_or_zero();
            let pa = area_pdf(y, z, wo);
            if pa > 0.0 {
                let (f, pl) = half.lobe_cos_and_pdf(wi, wo, cb);
                sum += w * f / (pl + pa);
            }
        }
        if kernel > 0.0 {
            lobe += sum / kernel;
        }
    }
    let proj = projection(&ys);
    if proj <= 0.0 {
        return 0.0;
    }
    lobe * (ys.len() as f32 / used.len() as f32) / proj
}

/// Where the ray from `y` along `d` meets the front of planar convex patch `k`, if it does.
fn meets(y: Vec3, d: Vec3, k: &PatchGeom) -> Option<Vec3> {
    let den = d.dot(k.normal);
    if den >= 0.0 {
        return None;
    }
    let t = (k.center - y).dot(k.normal) / den;
    if t <= 0.0 {
        return None;
    }
    let p = y + d * t;
    let v = k.vertices();
    (0..v.len()).all(|e| (v[(e + 1) % v.len()] - v[e]).cross(p - v[e]).dot(k.normal) >= 0.0).then_some(p)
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
pub(super) enum FarGeom {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rgb::Rgb;
    use crate::scene::{MaterialId, Polygon};

    fn patch(input: u32, corners: &[Vec3]) -> PatchGeom {
        let p = Polygon::new(corners, MaterialId(0), Rgb::splat(0.0), String::new()).expect("a quad");
        PatchGeom::root(input, &p)
    }

    /// `S_kji` for a point reflector at `y` by brute force: midpoint grids over `i` and `k`.
    fn quadrature(y: Vec3, n: Vec3, i: &PatchGeom, k: &PatchGeom, alpha: f32, theta_bound: f32) -> f64 {
        let (si, sk) = (48, 160);
        let grid = |side: u32, a: u32| {
            Vec2::new(((a % side) as f32 + 0.5) / side as f32, ((a / side) as f32 + 0.5) / side as f32)
        };
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for a in 0..si * si {
            let d = i.point(grid(si, a)) - y;
            let wi = d.normalize();
            let g = f64::from((n.dot(wi) * -i.normal.dot(wi) / d.length_squared()).max(0.0));
            let mut lobe = 0.0f64;
            for b in 0..sk * sk {
                let e = k.point(grid(sk, b)) - y;
                let wo = e.normalize();
                let dw = f64::from((-k.normal.dot(wo)).max(0.0) / e.length_squared());
                lobe += f64::from(glossy_lobe(n, wi, wo, alpha, theta_bound) * n.dot(wo).max(0.0)) * dw;
            }
            num += g * lobe * f64::from(k.area) / f64::from(sk * sk);
            den += g;
        }
        let proj = PI * crate::geometry::form_factor::form_factor_point_polygon(y, n, k.vertices(), k.normal);
        num / den / f64::from(proj)
    }

    #[test]
    fn points_on_the_reflector_steady_a_narrow_lobe_mean_whose_footprint_crosses_the_receiver() {
        // A lamp above a reflector j whose α = 500 reflection sweeps across the top edge of a
        // wall k as the point on j moves: where on j the light reflects decides how much of
        // the footprint lands on k. Over 200 seeds the estimate's relative spread is 0.112 with
        // 4x4 points of 2 samples, 0.158 with 2x2 of 16 (4x4 of 4: 0.077; 8x8 of 1: 0.084).
        let j = patch(
            0,
            &[
                Vec3::new(-0.5, 0., -0.5),
                Vec3::new(-0.5, 0., 0.5),
                Vec3::new(0.5, 0., 0.5),
                Vec3::new(0.5, 0., -0.5),
            ],
        );
        let lamp = patch(
            1,
            &[
                Vec3::new(-1.6, 2., -0.1),
                Vec3::new(-1.4, 2., -0.1),
                Vec3::new(-1.4, 2., 0.1),
                Vec3::new(-1.6, 2., 0.1),
            ],
        );
        let wall = patch(
            2,
            &[Vec3::new(2., 1., -1.), Vec3::new(2., 1., 1.), Vec3::new(2., 3., 1.), Vec3::new(2., 3., -1.)],
        );
        let info = InputInfo {
            root: j,
            rho_d: Rgb::splat(0.1),
            rho_s: Rgb::splat(0.6),
            alpha: 500.0,
            theta_bound: 85f32.to_radians(),
            emits: false,
            sampled_emission: 0.0,
        };
        let spread = |sampling: (u32, u32)| {
            let v: Vec<f64> = (0..200)
                .map(|s| {
                    f64::from(mean_lobe_sampled(
                        &lamp,
                        &j,
                        &wall,
                        &info,
                        s,
                        (sampling.0, sampling.1, sampling.0),
                        |ys| lobe_projection(ys, j.normal, &wall),
                    ))
                })
                .collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
            (mean, var.sqrt() / mean)
        };
        let (old_mean, old) = spread((2, 16));
        let (new_mean, new) = spread((LOBE_POINT_SIDE, LOBE_SAMPLES));
        assert!(old_mean > 0.0 && (new_mean / old_mean - 1.0).abs() < 0.05, "{new_mean} against {old_mean}");
        assert!(new < 0.8 * old, "relative spread {new} with the points, {old} with 2x2 of 16");
    }

    #[test]
    fn the_triple_lobe_estimate_is_the_mean_of_the_lobe_over_both_patches() {
        // A small floor patch j at the foot of a wall k, lit by a ceiling i above it (near: its
        // directions are drawn over its solid angle) and by a small far patch (drawn by area).
        // Pairing the strata of i and k one for one made the mean over corresponding corners
        // only: 0.671 where the two patches' mean is 0.714. From the ceiling the estimate stands
        // 1.4-2.1% above the quadrature (each point's mean is a ratio to its own kernel sum;
        // 2.1% at α = 300 over 4096 seeds too), from the far patch within 0.1%.
        let c = Vec3::new(0.25, 0.0, 0.25);
        let h = 0.01;
        let j = patch(
            0,
            &[
                c + Vec3::new(-h, 0., -h),
                c + Vec3::new(-h, 0., h),
                c + Vec3::new(h, 0., h),
                c + Vec3::new(h, 0., -h),
            ],
        );
        let k = patch(
            1,
            &[Vec3::new(0., 0., 0.), Vec3::new(0.5, 0., 0.), Vec3::new(0.5, 0.5, 0.), Vec3::new(0., 0.5, 0.)],
        );
        let ceiling = patch(
            2,
            &[
                Vec3::new(-1., 2., 0.5),
                Vec3::new(1.5, 2., 0.5),
                Vec3::new(1.5, 2., 3.),
                Vec3::new(-1., 2., 3.),
            ],
        );
        let far = patch(
            3,
            &[
                Vec3::new(0., 1.5, 4.),
                Vec3::new(0.4, 1.5, 4.),
                Vec3::new(0.4, 1.5, 4.4),
                Vec3::new(0., 1.5, 4.4),
            ],
        );
        for (name, i) in [("ceiling", ceiling), ("far patch", far)] {
            for alpha in [30.0f32, 300.0] {
                let info = InputInfo {
                    root: j,
                    rho_d: Rgb::splat(0.1),
                    rho_s: Rgb::splat(0.6),
                    alpha,
                    theta_bound: 85f32.to_radians(),
                    emits: false,
                    sampled_emission: 0.0,
                };
                let exact = quadrature(c, j.normal, &i, &k, alpha, info.theta_bound);
                let mean = |share: f32, seeds: u64| {
                    (0..seeds)
                        .map(|s| {
                            f64::from(mean_lobe(&i, &j, &k, &info, s, share, |ys| {
                                lobe_projection(ys, j.normal, &k)
                            }))
                        })
                        .sum::<f64>()
                        / seeds as f64
                };
                let full = mean(FULL_SHARE, 1024);
                assert!((full / exact - 1.0).abs() < 0.025, "{name}, α = {alpha}: {full} against {exact}");
                // A triple that carries little reads a quarter of the points or one: that costs
                // noise, not bias (over 16384 seeds all three within 0.5% of each other).
                let full = mean(FULL_SHARE, 16384);
                for share in [FULL_SHARE / 4.0, FULL_SHARE / 1000.0] {
                    let part = mean(share, 16384);
                    assert!(
                        (part / full - 1.0).abs() < 0.015,
                        "{name}, α = {alpha}, share {share}: {part} against {full} with all points"
                    );
                }
            }
        }
    }
}
