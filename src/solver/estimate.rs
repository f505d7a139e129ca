//! Error estimates (section 2.3, 4.2 and the appendix) and visibility estimates (section 4.3).

use glam::{Vec2, Vec3};

use crate::brdf::{facet_range, half_vector_cone, secant_range};
use crate::geometry::cone::{angle_range, sphere_cone};
use crate::geometry::form_factor::form_factor_disk;
pub use crate::geometry::form_factor::{pair_disk_form_factor, patch_form_factor};
use crate::geometry::patch::MAX_DEPTH;
use crate::geometry::{PatchGeom, Tracer};
use crate::sampling::{hash_words, Rng};
use crate::solver::SolverParams;

/// Which end of an interaction a split divides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Split the `from` patch.
    From,
    /// Split the `to` patch.
    To,
    /// Neither end may be split (Aeps, or the eye).
    None,
}

/// Relative difference below which two sizes (areas, radii, form factors) choosing a split
/// count as equal.
const TIE: f32 = 1e-3;

/// `a` at least `b`, with sizes within [`TIE`] of each other taken as equal. Equal patches are
/// common (a box's walls, the four children of any patch), and a split chosen by a plain
/// `a >= b` between them followed the last bits of their rounded coordinates: a room of
/// black glossy walls moved by a few room sizes refined 24% more triples than in place.
pub fn at_least(a: f32, b: f32) -> bool {
    a >= b * (1.0 - TIE)
}

/// True when a patch of this geometry may still be split: area above Aeps (section 3.2).
pub fn splittable(p: &PatchGeom, aeps_abs: f32) -> bool {
    p.area > aeps_abs && p.key.depth < MAX_DEPTH
}

/// How interaction `(from, to)` is split, whoever asks: the end of larger area, that is the end
/// with the larger form factor seen from the other (`Fd` to a disk grows with the disk's area),
/// among the ends that may be split. Being a function of the interaction alone, every
/// refinement that meets the interaction splits it the same way (section 3.2). `to == None` is
/// the eye, which is never split.
pub fn canonical_split(from: &PatchGeom, to: Option<&PatchGeom>, aeps_abs: f32) -> Side {
    let f = splittable(from, aeps_abs);
    let t = to.is_some_and(|t| splittable(t, aeps_abs));
    match (f, t) {
        (false, false) => Side::None,
        (true, false) => Side::From,
        (false, true) => Side::To,
        (true, true) => {
            let to_area = to.map_or(0.0, |t| t.area);
            if at_least(from.area, to_area) {
                Side::From
            } else {
                Side::To
            }
        }
    }
}

/// Radiance weights of the error estimates: an error in `R` matters in proportion to the
/// radiance it multiplies and to how much of it reaches the eye.
#[derive(Clone, Debug)]
pub struct Weights {
    /// Estimated outgoing radiance of each input polygon (max channel).
    pub radiance: Vec<f32>,
    /// The radiance scale errors are measured against (a typical reflected radiance).
    pub reference: f32,
    /// The ambient radiance estimate the weights were made from.
    pub ambient: f32,
}

/// Paper's geometric and reflection error estimates of one triple `(i, j, k)`.
#[derive(Clone, Copy, Debug)]
pub struct TripleEstimate {
    /// `π ΔF S`: the form-factor part (appendix, first term).
    pub geometric: f32,
    /// `π ΔS F`: the reflection part from the facet distribution (appendix, `Δcos^α θm` term).
    pub reflection: f32,
    /// The two secant terms of the appendix (`Δsec θi`, `Δsec θr`), tested against Ceps.
    pub secant: f32,
    /// Half-angle of the half-vector cone, for band limiting.
    pub gamma_m: f32,
    /// `Fd_ji`, the disk estimate of the form factor from `j` to `i`.
    pub fd_ji: f32,
    /// `Fd_jk`, the disk estimate from `j` to `k` (0 for the eye).
    pub fd_jk: f32,
    /// `π S ρs / F`-free bound: the lobe's factor at the cones' largest `cos^α θm` and secants,
    /// so that `peak · F` is the most a triple of form factor `F` can carry.
    pub peak: f32,
}

/// The far end of a triple: a patch, or the eye (a point).
#[derive(Clone, Copy, Debug)]
pub enum Far<'a> {
    /// A receiving patch.
    Patch(&'a PatchGeom),
    /// The eye position.
    Eye(Vec3),
}

impl Far<'_> {
    /// Centre and bounding radius.
    pub fn sphere(&self) -> (Vec3, f32) {
        match self {
            Far::Patch(p) => (p.center, p.radius),
            Far::Eye(e) => (*e, 0.0),
        }
    }
}

/// `ΔF` from the disk estimate: proportional to `Fd²` (section 4.2) when the pair sees each
/// other fully; a partly occluded pair is uncertain by as much of its form factor as the
/// visible fraction leaves in doubt (`min(v, 1 - v)`), so a pair nearly all seen or nearly
/// all hidden is not split for the sake of a sliver of shadow.
pub fn form_factor_error(fd: f32, visibility: f32) -> f32 {
    let v = visibility.clamp(0.0, 1.0);
    (fd * fd).max(fd * v.min(1.0 - v))
}

/// Estimates for triple `(i, j, k)` with reflector `j` of glossy reflectance `rho_s` (max
/// channel), exponent `alpha` and horizon bound `theta_bound`. `None` when the cones show
/// that no light can be carried (past the horizon bound).
pub fn triple_estimate(
    i: &PatchGeom,
    j: &PatchGeom,
    k: Far<'_>,
    rho_s: f32,
    alpha: f32,
    theta_bound: f32,
    vis_ij: f32,
) -> Option<TripleEstimate> {
    let n = j.normal;
    let fd_ji = form_factor_disk(j.center, n, i.center, i.normal, i.area);
    let fd_jk = match k {
        Far::Patch(p) => form_factor_disk(j.center, n, p.center, p.normal, p.area),
        Far::Eye(_) => 0.0,
    };
    // ΔF from the larger of the two disk estimates: a coarse j near a small i is coarse too.
    let df = form_factor_error(fd_ji.max(form_factor_disk(i.center, i.normal, j.center, n, j.area)), vis_ij);
    let lobe = Lobe { rho_s, alpha, theta_bound };
    lobe_bounds(j, (i.center, i.radius), k.sphere(), (fd_ji, df), lobe).map(|mut e| {
        e.fd_jk = fd_jk;
        e
    })
}

/// A glossy reflector's lobe: `ρs` (max channel), exponent and horizon bound.
#[derive(Clone, Copy, Debug)]
pub struct Lobe {
    /// Glossy reflectance, max channel.
    pub rho_s: f32,
    /// Exponent α.
    pub alpha: f32,
    /// Horizon bound of the self-shadowing term.
    pub theta_bound: f32,
}

/// The appendix's estimates for a triple through reflector `j` whose source and receiver lie in
/// the spheres `i` and `k` (centre, radius; radius 0 for the eye), given the form factor `F_ji`
/// (or a bound on it) and its error `ΔF`: the bounding cones from `j`'s sphere to both, the
/// `cos^α θm`, `sec θi` and `sec θr` intervals over them. `None` when the cones lie past the
/// horizon bound. (`fd_jk` is left 0 for the caller.)
pub fn lobe_bounds(
    j: &PatchGeom,
    (ic, ir): (Vec3, f32),
    (kc, kr): (Vec3, f32),
    (fd_ji, df): (f32, f32),
    lobe: Lobe,
) -> Option<TripleEstimate> {
    let n = j.normal;
    let ci = sphere_cone(j.center, j.radius, ic, ir);
    let cr = sphere_cone(j.center, j.radius, kc, kr);
    let (ti_lo, ti_hi) = angle_range(n, &ci);
    let (tr_lo, tr_hi) = angle_range(n, &cr);
    let sec_i = secant_range(ti_lo, ti_hi, lobe.theta_bound)?;
    let sec_r = secant_range(tr_lo, tr_hi, lobe.theta_bound)?;
    let wm = (ci.axis + cr.axis).normalize_or(n);
    let theta_m = n.dot(wm).clamp(-1.0, 1.0).acos();
    let gamma_m = half_vector_cone(ci.half_angle, cr.half_angle, ci.axis.dot(wm));
    let cos_m = facet_range(theta_m - gamma_m, theta_m + gamma_m, lobe.alpha);
    let c = lobe.rho_s * (lobe.alpha + 2.0) / 8.0;
    let geometric = c * df * cos_m.max * sec_i.max * sec_r.max;
    let reflection = c * fd_ji * cos_m.half_width() * sec_i.max * sec_r.max;
    let secant =
        c * fd_ji * (sec_i.half_width() * cos_m.max * sec_r.max + sec_r.half_width() * cos_m.max * sec_i.max);
    let peak = c * cos_m.max * sec_i.max * sec_r.max;
    Some(TripleEstimate { geometric, reflection, secant, gamma_m, fd_ji, fd_jk: 0.0, peak })
}

/// The tolerances a triple's three error estimates are held to: section 3.2's `Feps`, `Seps`
/// and `Ceps` times one factor, 1 except in a first pass whose solution only weighs the
/// second's sources. Every triple, with patch or cluster ends, is judged by this one oracle.
#[derive(Clone, Copy, Debug)]
pub struct TripleTolerances {
    /// Of the geometric error (the error of `F_ji`).
    pub geometric: f32,
    /// Of the reflection error (the lobe's variation over the cones).
    pub reflection: f32,
    /// Of the secant error (the obliquity terms' variation over the cones).
    pub secant: f32,
}

/// What a triple's error estimates ask of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TripleVerdict {
    /// Every error is under its tolerance: link it.
    Link,
    /// Split it; `reflection` when the reflection or secant error is over (SubdivS chooses the
    /// end), else the geometric error alone is (SubdivG).
    Split { reflection: bool },
}

impl TripleTolerances {
    /// `factor` times the parameters' tolerances.
    pub fn scaled(params: &SolverParams, factor: f32) -> TripleTolerances {
        TripleTolerances {
            geometric: factor * params.feps,
            reflection: factor * params.seps,
            secant: factor * params.ceps,
        }
    }

    /// The verdict on a triple of weighted errors `(geometric, reflection, secant)`.
    pub fn verdict(&self, (eg, es, ec): (f32, f32, f32)) -> TripleVerdict {
        if eg < self.geometric && es < self.reflection && ec < self.secant {
            TripleVerdict::Link
        } else {
            TripleVerdict::Split { reflection: es >= self.reflection || ec >= self.secant }
        }
    }
}

/// True when some corner of `p` lies strictly in front of the plane of `q`.
pub fn in_front_of(p: &PatchGeom, q: &PatchGeom, eps: f32) -> bool {
    p.vertices().iter().any(|c| q.normal.dot(*c - q.center) > eps)
}

/// Fraction of `rays` jittered segments between `a` and `b` that reach unoccluded: stratified
/// points on both patches, seeded by the pair's names so the estimate is reproducible. Only
/// segments whose ends face each other count: one that leaves a patch backwards carries no
/// light (the form factor clips it away), and counting it as blocked would darken every pair
/// whose patches straddle each other's planes twice over (a box standing on the floor).
pub fn visibility(tracer: &Tracer, a: &PatchGeom, b: &PatchGeom, rays: u32, seed: u64) -> f32 {
    let ([a0, a1], [b0, b1]) = (a.key.words(), b.key.words());
    let rng = Rng::new(hash_words(&[seed, a0, a1, b0, b1]));
    let eps = tracer.epsilon();
    // Stratified on both ends, the second's strata shuffled against the first's.
    visible_fraction(tracer, a, rays, rng, |ub| (b.point(ub) + b.normal * eps, Some(b.normal)))
}

/// The points of patch `a` that the scene's back faces do not enclose (floor under a box that
/// stands on it, a wall behind a slab sunk into it), among `points` (rounded up to a square)
/// stratified points, each lifted off the surface: a point is exposed when one of
/// `EXPOSURE_DIRECTIONS` cosine-distributed rays escapes or meets a front face. An enclosed
/// part receives nothing and is seen by nothing, so what the patch's pixels and receivers see is
/// what its exposed part gathers. `None` unless the patch is partly enclosed (every point
/// exposed, or none). Seeded by the patch's name.
pub fn exposed_points(tracer: &Tracer, a: &PatchGeom, points: u32, seed: u64) -> Option<Vec<Vec3>> {
    let [a0, a1] = a.key.words();
    let mut rng = Rng::new(hash_words(&[seed, a0, a1, crate::sampling::salt::EXPOSURE]));
    let side = (points as f32).sqrt().ceil().max(1.0) as u32;
    let eps = tracer.epsilon();
    // A frame of the patch's own (so the rays turn with the scene): its first edge and normal.
    let t = (a.corners[1] - a.corners[0]).normalize_or_zero();
    let (t, b) = if t == Vec3::ZERO { a.normal.any_orthonormal_pair() } else { (t, a.normal.cross(t)) };
    let mut exposed = Vec::new();
    for s in 0..side * side {
        let (sx, sy) = ((s % side) as f32, (s / side) as f32);
        let ua = Vec2::new((sx + rng.next_f32()) / side as f32, (sy + rng.next_f32()) / side as f32);
        let pa = a.point(ua) + a.normal * eps;
        let escapes = (0..EXPOSURE_DIRECTIONS).any(|d| {
            // One direction per azimuth sector, cosine-distributed in elevation.
            let phi = std::f32::consts::TAU * (d as f32 + rng.next_f32()) / EXPOSURE_DIRECTIONS as f32;
            let u = rng.next_f32();
            let r = u.sqrt();
            let dir = t * (r * phi.cos()) + b * (r * phi.sin()) + a.normal * (1.0 - u).max(0.0).sqrt();
            tracer.intersect(pa, dir, eps).is_none_or(|hit| hit.front)
        });
        if escapes {
            exposed.push(pa);
        }
    }
    (!exposed.is_empty() && exposed.len() < (side * side) as usize).then_some(exposed)
}

/// Points a patch's exposed part is found from (an element's, a reflector's), for
/// [`exposed_points`].
pub const EXPOSURE_POINTS: u32 = 36;

/// Rays a point of [`exposed_points`] tries before it counts as enclosed.
const EXPOSURE_DIRECTIONS: u32 = 4;

/// Visibility from the given points of patch `a` (its exposed ones) to patch `b`: at least
/// `rays` segments, cycling over the points, to uniform points on `b`, over the pairs that face
/// each other (as [`visibility`]).
pub fn visibility_from_points(
    tracer: &Tracer,
    a: &PatchGeom,
    points: &[Vec3],
    b: &PatchGeom,
    rays: u32,
    seed: u64,
) -> f32 {
    if points.is_empty() {
        return 1.0;
    }
    let ([a0, a1], [b0, b1]) = (a.key.words(), b.key.words());
    let mut rng = Rng::new(hash_words(&[seed, a0, a1, b0, b1, crate::sampling::salt::EXPOSURE]));
    let eps = tracer.epsilon();
    let n = (rays as usize).div_ceil(points.len()) * points.len();
    let pairs =
        points.iter().cycle().take(n).map(|&pa| {
            (pa, b.point(Vec2::new(rng.next_f32(), rng.next_f32())) + b.normal * eps, Some(b.normal))
        });
    fraction_seen(tracer, a.normal, pairs)
}

/// Visibility between patch `a` and a point (the eye).
pub fn visibility_to_point(tracer: &Tracer, a: &PatchGeom, p: Vec3, rays: u32, seed: u64) -> f32 {
    let [a0, a1] = a.key.words();
    let rng = Rng::new(hash_words(&[seed, a0, a1, crate::sampling::salt::EYE_VISIBILITY]));
    visible_fraction(tracer, a, rays, rng, |_| (p, None))
}

/// Shared loop of the visibility estimates: `rays` (rounded up to a square) stratified points
/// on `a`, each tested against the far end `target` gives (a point, and its surface's normal
/// unless it is the eye), over the pairs that face each other; 1 when none does (the form
/// factor is then zero or nearly, and decides).
fn visible_fraction(
    tracer: &Tracer,
    a: &PatchGeom,
    rays: u32,
    mut rng: Rng,
    target: impl Fn(Vec2) -> (Vec3, Option<Vec3>),
) -> f32 {
    let side = (rays as f32).sqrt().ceil().max(1.0) as u32;
    let n = side * side;
    let eps = tracer.epsilon();
    // The far end's strata in a random order, so that each end is stratified and the pairs
    // between them are not.
    let mut order: Vec<u32> = (0..n).collect();
    rng.shuffle(&mut order);
    let jitter = |s: u32, rng: &mut Rng| {
        let (sx, sy) = ((s % side) as f32, (s / side) as f32);
        Vec2::new((sx + rng.next_f32()) / side as f32, (sy + rng.next_f32()) / side as f32)
    };
    let pairs = (0..n).map(move |s| {
        let pa = a.point(jitter(s, &mut rng)) + a.normal * eps;
        let (pb, nb) = target(jitter(order[s as usize], &mut rng));
        (pa, pb, nb)
    });
    fraction_seen(tracer, a.normal, pairs)
}

/// The fraction of segments `(pa, pb)` from a surface of normal `na` to a point `pb` (on a
/// surface of normal `nb`, or the eye) that arrive, over those whose ends face each other; 1
/// when none does.
fn fraction_seen(tracer: &Tracer, na: Vec3, pairs: impl Iterator<Item = (Vec3, Vec3, Option<Vec3>)>) -> f32 {
    let (mut seen, mut facing) = (0u32, 0u32);
    for (pa, pb, nb) in pairs {
        let d = pb - pa;
        if na.dot(d) <= 0.0 || nb.is_some_and(|nb| nb.dot(d) >= 0.0) {
            continue;
        }
        facing += 1;
        if tracer.visible(pa, pb) {
            seen += 1;
        }
    }
    if facing == 0 {
        1.0
    } else {
        seen as f32 / facing as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rgb::Rgb;
    use crate::scene::{MaterialId, Polygon};

    #[test]
    fn a_triple_links_only_under_all_three_tolerances_and_splits_for_reflection_when_its_lobe_or_secant_is_over(
    ) {
        let params = SolverParams::default();
        let tol = TripleTolerances::scaled(&params, 4.0);
        assert_eq!(tol.geometric, 4.0 * params.feps);
        let (g, r, c) = (tol.geometric, tol.reflection, tol.secant);
        let under = |x: f32| 0.99 * x;
        assert_eq!(tol.verdict((under(g), under(r), under(c))), TripleVerdict::Link);
        assert_eq!(tol.verdict((g, under(r), under(c))), TripleVerdict::Split { reflection: false });
        assert_eq!(tol.verdict((under(g), r, under(c))), TripleVerdict::Split { reflection: true });
        assert_eq!(tol.verdict((under(g), under(r), c)), TripleVerdict::Split { reflection: true });
        // The same errors pass a first pass's looser tolerances and fail the parameters' own.
        let strict = TripleTolerances::scaled(&params, 1.0);
        assert_eq!(strict.verdict((under(g), under(r), under(c))), TripleVerdict::Split { reflection: true });
    }

    /// A parallelogram of random size and orientation about a random centre in a 4-unit box.
    fn random_patch(rng: &mut Rng, input: u32) -> PatchGeom {
        let unit = |rng: &mut Rng| {
            Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5).normalize_or(Vec3::Z)
        };
        let c = 4.0 * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let n = unit(rng);
        let a = n.any_orthonormal_vector();
        let b = n.cross(a);
        let (sa, sb) = (0.05 + 2.0 * rng.next_f32(), 0.05 + 2.0 * rng.next_f32());
        let corners = [c - sa * a - sb * b, c + sa * a - sb * b, c + sa * a + sb * b, c - sa * a + sb * b];
        let poly = Polygon::new(&corners, MaterialId(0), Rgb::BLACK, String::new()).expect("a valid quad");
        PatchGeom::root(input, &poly)
    }

    /// The peak (and so every estimate built on the same cones) bounds the lobe factor
    /// `c cos^α θm sec θi sec θr` at every pair of directions between points of the three
    /// patches, however near they lie: where a receiver's sphere met the reflector's, the
    /// half-vector cone was capped at a right angle and a receiver round a slab's edge read
    /// zero while its light was a few times the lobe's mean.
    #[test]
    fn the_peak_bounds_the_lobe_between_any_points_of_the_three_patches() {
        let mut rng = Rng::new(5);
        let (alpha, bound) = (100.0f32, 85f32.to_radians());
        let mut checked = 0;
        for _ in 0..3000 {
            let (i, j, k) = (random_patch(&mut rng, 0), random_patch(&mut rng, 1), random_patch(&mut rng, 2));
            let lobe = Lobe { rho_s: 1.0, alpha, theta_bound: bound };
            let Some(est) = lobe_bounds(&j, (i.center, i.radius), (k.center, k.radius), (1.0, 0.0), lobe)
            else {
                continue;
            };
            for _ in 0..32 {
                let x = i.point(Vec2::new(rng.next_f32(), rng.next_f32()));
                let y = j.point(Vec2::new(rng.next_f32(), rng.next_f32()));
                let z = k.point(Vec2::new(rng.next_f32(), rng.next_f32()));
                let (wi, wr) = ((x - y).normalize(), (z - y).normalize());
                let (ci, cr) = (j.normal.dot(wi), j.normal.dot(wr));
                if ci <= bound.cos() || cr <= bound.cos() {
                    continue;
                }
                let cm = j.normal.dot((wi + wr).normalize()).max(0.0);
                let value = (alpha + 2.0) / 8.0 * cm.powf(alpha) / (ci * cr);
                assert!(
                    value <= est.peak * 1.001 + 1e-30,
                    "lobe {value} past the peak {} (i {:?}, j {:?}, k {:?})",
                    est.peak,
                    i.center,
                    j.center,
                    k.center
                );
                checked += 1;
            }
        }
        assert!(checked > 10_000, "only {checked} point triples in front");
    }
}
