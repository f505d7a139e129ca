//! The lobe mean `S_kji` of a triple whose lobe its patches cannot resolve (section 2.3's
//! `S`, where Aeps stops the refinement first): the mean of the glossy lobe over the directions
//! from the reflector into the receiver, by multiple importance sampling.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use super::InputInfo;
use crate::brdf::HalfVectorLobe;
use crate::geometry::solid_angle::SphericalPolygon;
use crate::geometry::PatchGeom;
use crate::sampling::{hash_words, Rng};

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
pub(super) fn mean_lobe(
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
pub(super) fn lobe_projection(ys: &[Vec3], n: Vec3, k: &PatchGeom) -> f32 {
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
    let mut at = Rng::new(hash_words(&[seed, crate::sampling::salt::LOBE_POINTS, j0, j1, k0, k1]));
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
    let mut rng =
        Rng::new(hash_words(&[seed, crate::sampling::salt::LOBE_DIRECTIONS, i0, i1, j0, j1, k0, k1]));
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

#[cfg(test)]
mod tests;
