//! Refinement of triples through glossy reflectors (section 3.2, `Refine(ij, jk)`): the
//! appendix's error estimates from the bounding cones, `SubdivS` / `SubdivG` choosing the patch
//! to split, and `Link(ij, jk)` recording the area reflectance `R_kji`.

use std::f32::consts::PI;

use glam::Vec3;
use rayon::prelude::*;

use super::lobe_mean::{lobe_projection, mean_lobe};
use super::memo::PairValue;
use super::{RefineContext, ROOT_VISIBILITY_RAYS};
use crate::brdf::{band_limited_exponent, glossy_lobe};
use crate::geometry::form_factor::form_factor_disk;
use crate::geometry::{PatchGeom, PatchKey};
use crate::solver::estimate::{
    at_least, canonical_split, exposed_points, in_front_of, patch_form_factor, splittable, triple_estimate,
    visibility, visibility_from_points, visibility_to_point, Far, Side, TripleVerdict, EXPOSURE_POINTS,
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
            self.refine_triple(&pi, &pj, far, (vis_ij, vis_jk), scale, &mut out);
        }
        out
    }

    /// `Refine(ij, jk, Feps, Seps, Aeps)` of section 3.2; `scale` times the source's radiance
    /// weighs the errors.
    pub(super) fn refine_triple(
        &self,
        i: &PatchGeom,
        j: &PatchGeom,
        k: FarGeom,
        (vis_ij, vis_jk): (f32, f32),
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
                .chain(pk.vertices().iter().map(|&c| pk.center + CORNER_INSET * (c - pk.center)))
                .map(|x| form_factor_disk(x, pk.normal, j.center, j.normal, j.area))
                .fold(LEAST_REACH, f32::max),
            FarGeom::Eye(_) => 1.0,
        };
        let reach = match k {
            FarGeom::Patch(pk) => reach * self.receiver_importance(pk.key),
            FarGeom::Eye(_) => reach,
        };
        let (mut eg, es, ec) =
            (est.geometric * w * reach, est.reflection * w * reach, est.secant * w * reach);
        // A source straddling the reflector's plane (or the reflector the source's) is only
        // partly in front: the centre-based estimates can read zero while half of it shines.
        // Split it until it is clear of the plane, as the Lambertian refinement does, down to
        // STRADDLE_SPLIT_AEPS. The same holds for a receiver straddling the reflector's plane (the floor a glossy
        // slab stands on): with its centre behind the slab the triple reads zero, and the light
        // the slab throws on the floor in front of it was lost. And for a reflector straddling
        // the receiver's plane (a glossy floor running on under a box): linked with the box's
        // face while coarse, its centre's narrow lobe read little of what its part in front of
        // the face reflects, and the face came out 10-15% dark. That one is split down to
        // CONTACT_SPLIT_AEPS.
        let tol = self.triple_tolerances();
        let coarse = STRADDLE_SPLIT_AEPS * self.aeps_abs;
        let k_straddles = match k {
            FarGeom::Patch(pk) => {
                (pk.area > coarse && self.straddles(&pk, j))
                    || (j.area > CONTACT_SPLIT_AEPS * self.aeps_abs && self.straddles(j, &pk))
            }
            FarGeom::Eye(_) => false,
        };
        if (i.area > coarse && self.straddles(i, j))
            || (j.area > coarse && self.straddles(j, i))
            || k_straddles
        {
            eg = eg.max(tol.geometric);
        }
        let verdict = tol.verdict((eg, es, ec));
        if verdict == TripleVerdict::Link {
            // Toward a patch the stored S stands for the lobe's average over the triple's cones:
            // band limit it to the half-vector cone so a lobe narrower than the receiver is not
            // read as zero between the centres (toward the eye the view integrates per pixel).
            let alpha = match k {
                FarGeom::Patch(_) => band_limited_exponent(info.alpha, est.gamma_m),
                FarGeom::Eye(_) => info.alpha,
            };
            let share = est.peak * w * reach / tol.reflection;
            self.link_triple(i, j, k, vis_ij, (alpha, share), out);
            return;
        }
        let reflection_limited = verdict == TripleVerdict::Split { reflection: true };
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
                let share = est.peak * w * reach / tol.reflection;
                self.link_triple(i, j, k, vis_ij, (alpha, share), out);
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
                    self.refine_triple(ci, cj, *ck, (*vij, *vjk), scale, &mut part);
                    part
                })
                .collect();
            out.extend(parts.into_iter().flatten());
        } else {
            for (ci, cj, ck, vij, vjk) in tasks {
                self.refine_triple(&ci, &cj, ck, (vij, vjk), scale, out);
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
    fn link_triple(
        &self,
        i: &PatchGeom,
        j: &PatchGeom,
        k: FarGeom,
        vis: f32,
        (alpha, share): (f32, f32),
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

/// Where a receiving patch's corners are read for its reach, as a fraction of the way from its
/// centre: just inside, so each point lies on the patch and in front of any plane it touches.
const CORNER_INSET: f32 = 0.999;

/// The least reach of a receiving patch: a receiver behind the reflector's plane at every point
/// read still weighs its triple's errors a little, so that no error reads exactly zero.
const LEAST_REACH: f32 = 1e-6;

/// Multiples of Aeps down to which a source or receiver straddling the reflector's plane (or
/// the reflector the source's) is split: along the line where they cross the pieces straddle
/// for ever, so the split stops a few pieces short of the finest level.
const STRADDLE_SPLIT_AEPS: f32 = 16.0;

/// Multiples of Aeps down to which a reflector straddling its receiver's plane is split: finer
/// than [`STRADDLE_SPLIT_AEPS`], as the pieces along the contact line light the receiver's foot.
const CONTACT_SPLIT_AEPS: f32 = 4.0;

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
    use crate::brdf::{glossy_albedo, max_glossy_albedo};
    use crate::geometry::cluster::ClusterTree;
    use crate::geometry::Tracer;
    use crate::rgb::Rgb;
    use crate::scene::{Camera, Material, MaterialId, Polygon, Scene};
    use crate::solver::SolverParams;

    /// A closed box of black glossy walls (ρs 0.7, α 25), the half-width-1 cube about the origin.
    fn glossy_box() -> Scene {
        let polygons = crate::scene::box_corners(Vec3::splat(-1.0), Vec3::splat(1.0))
            .iter()
            .filter_map(|c| Polygon::new(c, MaterialId(0), Rgb::BLACK, String::new()))
            .collect();
        let mut m = Material::lambertian("glossy", Rgb::BLACK);
        m.specular = Rgb::splat(0.7);
        m.exponent = 25.0;
        Scene::new(polygons, vec![m], Camera::look_at(Vec3::ZERO, -Vec3::Z, Vec3::Y, 1.0))
    }

    fn elements(ctx: &RefineContext<'_>, depth: u32) -> Vec<PatchGeom> {
        let mut out: Vec<PatchGeom> = ctx.inputs.iter().map(|info| info.root).collect();
        for _ in 0..depth {
            out = out.iter().flat_map(|e| e.children()).collect();
        }
        out
    }

    /// The area reflectances `link_triple` records, summed over the sources of one receiver,
    /// are the lobe's directional albedo (energy, the paper's property 1: `Σ_i R_kji ≤ 1`), for
    /// the centre lobe and for the lobe mean alike; and for the centre lobe
    /// `A_k F_kj R_kji = A_i F_ij R_ijk` (reciprocity, property 2). The lobe mean is not
    /// reciprocal and is not asked to be: it averages the lobe over the receiver's directions
    /// from points of `j`, not over the source's too (on quarter-face elements at α 12.5 the two
    /// sides differ by a tenth at the median, at worst by nine tenths).
    #[test]
    fn linked_area_reflectances_conserve_energy_and_the_centre_lobe_is_reciprocal() {
        let scene = glossy_box();
        let tracer = Tracer::new(&scene);
        let tree = ClusterTree::new(&scene);
        let params = SolverParams::default();
        let ctx = RefineContext::new(&scene, &tree, &tracer, &params);
        let (coarse, fine) = (elements(&ctx, 2), elements(&ctx, 4));
        let (alpha, theta_bound) = (ctx.inputs[0].alpha, ctx.inputs[0].theta_bound);
        let link = |i: &PatchGeom, j: &PatchGeom, k: &PatchGeom, (a, share): (f32, f32)| {
            let mut out = Vec::new();
            ctx.link_triple(i, j, FarGeom::Patch(*k), 1.0, (a, share), &mut out);
            out.first().map_or(0.0, |l| l.r.r)
        };
        let (mut sums, mut pairs) = (0, 0);
        // The centre lobe, and a lobe mean over each source (band limited to half the exponent,
        // with a share that reads every point): the midpoint rule over 1,280 sources within 5%,
        // the mean's sampling within 12%.
        for (lobe, within) in [((alpha, 0.0), 0.05), ((alpha / 2.0, 1e9), 0.12)] {
            let bound = 0.7 * max_glossy_albedo(lobe.0, theta_bound);
            for (b, j) in coarse.iter().enumerate().step_by(3) {
                // The midpoint rule holds for patches small against their distances: reflectors
                // away from the box's edges, receivers off their face and up to 70° from normal.
                let in_face = (j.center - j.normal * j.normal.dot(j.center)).abs().max_element();
                if in_face > 0.5 {
                    continue;
                }
                for (c, k) in coarse.iter().enumerate().step_by(5) {
                    let theta_r = j.normal.dot((k.center - j.center).normalize()).acos();
                    if k.key.input == j.key.input || b == c || theta_r > 70f32.to_radians() {
                        continue;
                    }
                    let sum: f32 =
                        fine.iter().filter(|i| i.key.input != j.key.input).map(|i| link(i, j, k, lobe)).sum();
                    let albedo = 0.7 * glossy_albedo(theta_r, lobe.0, theta_bound);
                    assert!(sum <= 1.0 && sum <= (1.0 + within) * bound, "Σ_i R_kji = {sum}, bound {bound}");
                    assert!((sum - albedo).abs() <= within * albedo, "Σ_i R_kji = {sum}, albedo {albedo}");
                    sums += 1;
                    if lobe.1 > 0.0 {
                        continue;
                    }
                    for i in coarse.iter().step_by(7).filter(|i| i.key.input != j.key.input && i.key != k.key)
                    {
                        let lhs = k.area * patch_form_factor(k, j).0 * link(i, j, k, lobe);
                        let rhs = i.area * patch_form_factor(i, j).0 * link(k, j, i, lobe);
                        let scale = lhs.max(rhs);
                        if scale > 1e-6 {
                            assert!((lhs - rhs).abs() <= 0.02 * scale + 1e-7, "reciprocity {lhs} vs {rhs}");
                            pairs += 1;
                        }
                    }
                }
            }
        }
        assert!(sums >= 100 && pairs >= 200, "{sums} sums and {pairs} pairs checked");
    }
}
