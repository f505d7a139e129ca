//! The glossy part of a pixel: the transport toward the eye through one reflector point from
//! an eye link's source, read finer or split where the lobe resolves the source.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::{Vec2, Vec3};

use super::eye::{EyeSource, View};
use super::shadows::PixelShadows;
use super::surface::{Shading, SurfacePoint};
use super::terms::{element_terms, Term, TermKind};
use crate::brdf::{band_limited_exponent, glossy_lobe};
use crate::geometry::form_factor::form_factor_point_patch;
use crate::geometry::patch::locate_child;
use crate::geometry::{PatchGeom, PatchKey};
use crate::scene::Scene;
use crate::solver::Hierarchy;

/// The glossy transport toward the eye through one point `x` of a reflector with normal `n`,
/// seen from direction `wr`: `π F(x, piece) fg(piece -> x -> eye)` over the pieces of an eye
/// link's source, each reported with the hierarchy patch whose radiance it carries.
struct GlossyPoint<'h> {
    h: &'h Hierarchy,
    x: Vec3,
    n: Vec3,
    wr: Vec3,
    alpha: f32,
    theta_bound: f32,
    /// The mirror direction of `wr` about `n`.
    mirror: Vec3,
    /// Sine of the angular size (`RESOLVED_FRACTION` of the lobe) from which a piece is
    /// resolved by it, or more than 1 where none is.
    sin_resolved: f32,
    /// `cos` and `sin` of `REACH_LOBES` lobe widths: how far off the mirror direction a piece's
    /// edge may be and still matter (`None` when that takes in every direction).
    reach: Option<(f32, f32)>,
}

/// Levels of the hierarchy below an eye link's source that a pixel descends to read the
/// radiance of the part the lobe sees.
const SOURCE_DESCENT: u32 = 4;

/// Geometric splits of a source piece the lobe resolves, below the hierarchy's elements.
const SOURCE_SPLITS: u32 = 3;

/// A source piece wider (in bounding angle) than this share of the lobe is resolved by it: the
/// pixel reads its finer elements, or splits it. With the lobe read at the piece's centre, 1
/// left stripes on cube-slabs' α = 500 cube top where the lobe swept across the centres; read
/// at four points of each piece, 0.7 leaves the suite's errors within 0.0003 of 0.5's for
/// 20-40% less image time (128x128 seed 1), 1 moved them by up to 0.0008.
const RESOLVED_FRACTION: f32 = 0.7;

/// Lobe widths (half width at half maximum, in directions) off the mirror direction past which
/// a source piece is skipped: a Gaussian-like lobe keeps 2^-(REACH_LOBES²) of its light beyond,
/// 0.2% at 3 (at 4 the suite's image took 1.2-1.6 times as long, errors within 0.0002).
const REACH_LOBES: f32 = 3.0;

/// Where the lobe is read on a source piece, in its parameters: the midpoints of its 2x2
/// quarters. Fixed rather than jittered: a random offset a pixel turned the comb on grazing
/// glossy faces into noise (grazing-block 128x128 against 2048 spp, `trirad compare`: 0.053
/// with these points, 0.060 with them offset at random).
const PIECE_POINTS: [Vec2; 4] =
    [Vec2::new(0.25, 0.25), Vec2::new(0.75, 0.25), Vec2::new(0.25, 0.75), Vec2::new(0.75, 0.75)];

impl<'h> GlossyPoint<'h> {
    fn new(
        h: &'h Hierarchy,
        x: Vec3,
        n: Vec3,
        wr: Vec3,
        (alpha, theta_bound): (f32, f32),
    ) -> GlossyPoint<'h> {
        // Half-angle at half maximum of the lobe in the half vector, doubled for the incidence.
        let lobe = 2.0 * 0.5f32.powf(1.0 / alpha.max(1e-3)).clamp(-1.0, 1.0).acos();
        let resolved = RESOLVED_FRACTION * lobe;
        let sin_resolved = if resolved < FRAC_PI_2 { resolved.sin() } else { 2.0 };
        let far = REACH_LOBES * lobe;
        let reach = (far < PI).then(|| (far.cos(), far.sin()));
        let mirror = 2.0 * n.dot(wr) * n - wr;
        GlossyPoint { h, x, n, wr, alpha, theta_bound, mirror, sin_resolved, reach }
    }

    /// True when `src` has corners on both sides of the reflector's tangent plane at `x`.
    fn straddles(&self, src: &PatchGeom) -> bool {
        let side = |c: &Vec3| self.n.dot(*c - self.x);
        src.vertices().iter().any(|c| side(c) > 0.0) && src.vertices().iter().any(|c| side(c) < 0.0)
    }

    /// A point of `src` in front of the tangent plane at `x`: its centre, or else the mean of
    /// its corners in front.
    fn front_point(&self, src: &PatchGeom) -> Vec3 {
        if self.n.dot(src.center - self.x) > 0.0 {
            return src.center;
        }
        let (sum, count) = src
            .vertices()
            .iter()
            .filter(|c| self.n.dot(**c - self.x) > 0.0)
            .fold((Vec3::ZERO, 0u32), |(s, k), c| (s + *c, k + 1));
        if count == 0 {
            src.center
        } else {
            sum / count as f32
        }
    }

    /// The glossy transport toward the eye from cluster source `slot` of `sources` (a cluster
    /// and the direction its intensity is read along), per unit of that intensity: the lobe
    /// toward its centroid, band limited to its angular size, times `cos θx v / r²`. A cluster
    /// link is far by construction (its error bound held at the cluster's extent), so its
    /// centroid stands for it.
    fn cluster(&self, sources: &[(u32, Vec3)], slot: u32, vis: f32) -> Option<f32> {
        let c = &self.h.clusters.nodes[sources[slot as usize].0 as usize];
        let d = c.centroid - self.x;
        let r2 = d.length_squared();
        if r2 <= 0.0 {
            return None;
        }
        let dist = r2.sqrt();
        let wi = d / dist;
        let cos = self.n.dot(wi);
        if cos <= 0.0 {
            return None;
        }
        let size = (c.radius / dist).min(1.0).asin();
        let alpha = band_limited_exponent(self.alpha, 0.5 * size);
        let t = glossy_lobe(self.n, wi, self.wr, alpha, self.theta_bound) * cos * vis / r2;
        (t > 0.0).then_some(t)
    }

    /// Report `(patch, transport, point)` for the pieces of `src` (patch `idx` of the hierarchy when
    /// `in_h`, else a piece of it). A source far off the mirror direction contributes nothing.
    /// Where the lobe resolves the source, or the source straddles the tangent plane, the
    /// pixel reads the radiance of the hierarchy's finer patches, so a reflection shows the
    /// elements rather than their coarse average (which, straddling, includes a part the
    /// point cannot see). A piece the lobe still resolves is split geometrically (three
    /// levels at most) and, where still wider, the lobe is band limited to the piece's
    /// angular size (section 4.3, renormalised by its own `(α+2)/8π`), so a coarse source
    /// blurs the reflection rather than lose it between quadrature points. `point` is set on
    /// the pieces of an element the tangent plane cuts: the caller evaluates the element there.
    fn pieces(
        &self,
        src: &PatchGeom,
        (idx, in_h, exact): (u32, bool, bool),
        (descent, splits): (u32, u32),
        out: &mut impl FnMut(u32, f32, Option<Vec3>),
    ) {
        let d = src.center - self.x;
        let dist = d.length();
        if dist <= 0.0 {
            return;
        }
        // The piece's angular size, by its sine (the comparisons below in cosines and sines
        // rather than angles: the inverse functions were a tenth of the image's time).
        let sin_size = (src.radius / dist).min(1.0);
        let resolved = sin_size > self.sin_resolved;
        // A piece whose bounding sphere holds the point surrounds it: its centre's direction
        // says nothing (the floor piece a slab stands in, seen from the slab's foot). Else it
        // is skipped when its centre is more than its size and `REACH_LOBES` lobes off the
        // mirror direction: `cos off < cos(size + reach)`, where that sum is less than π.
        if let (true, Some((cos_reach, sin_reach))) = (src.radius < dist, self.reach) {
            let cos_size = (1.0 - sin_size * sin_size).max(0.0).sqrt();
            let within_pi = cos_reach >= 0.0 || sin_size < sin_reach;
            let cos_far = cos_size * cos_reach - sin_size * sin_reach;
            if within_pi && self.mirror.dot(d / dist) < cos_far {
                return;
            }
        }
        let patch = &self.h.patches[idx as usize];
        let straddles = self.straddles(src);
        if in_h && !patch.is_leaf() && descent < SOURCE_DESCENT && (resolved || straddles) {
            for &c in &patch.children {
                self.pieces(&self.h.patches[c as usize].geom, (c, true, false), (descent + 1, splits), out);
            }
            return;
        }
        // An element the reflector's plane cuts is mostly what the point cannot see (the floor
        // under a slab standing on it, in the slab's shadow): its average radiance is not what
        // the reflection shows. Its pieces in front are evaluated at their own points.
        let exact = exact || (in_h && patch.is_leaf() && straddles);
        if (resolved || (exact && straddles)) && splits < SOURCE_SPLITS {
            for c in src.children() {
                self.pieces(&c, (idx, false, exact), (descent, splits + 1), out);
            }
            return;
        }
        let f = form_factor_point_patch(self.x, self.n, src);
        if f <= 0.0 {
            return;
        }
        let alpha =
            if resolved { band_limited_exponent(self.alpha, 0.5 * sin_size.asin()) } else { self.alpha };
        let point = exact.then(|| self.front_point(src));
        // The lobe's mean over the piece, weighted by the point form factor's density: read
        // at the centre alone, the sum over pieces swells and shrinks as the mirror direction
        // sweeps across their centres, which a glossy wall seen at grazing showed as a comb of
        // stripes a few pixels apart.
        let (mut lobe, mut weight) = (0.0, 0.0);
        for uv in PIECE_POINTS {
            let to = src.point(uv) - self.x;
            let r2 = to.length_squared();
            let wi = to / r2.sqrt();
            let df = self.n.dot(wi).max(0.0) * src.normal.dot(-wi).max(0.0) / r2;
            if df > 0.0 {
                lobe += df * glossy_lobe(self.n, wi, self.wr, alpha, self.theta_bound);
                weight += df;
            }
        }
        if weight <= 0.0 {
            return;
        }
        out(idx, PI * f * lobe / weight, point);
    }
}

/// The samples of a pixel that see one glossy reflector patch through the same eye links.
/// Their glossy part is evaluated once, at their centroid: the lobe is wider than a pixel's
/// footprint at every exponent the suite holds (at α = 2000 its half-width at half maximum,
/// 0.053 rad, is twenty pixels of a 256x256 view with a 39° field), so a pixel's samples differ
/// in it by far less than its quadrature over a source piece errs; their shadow rays stay per
/// sample, stratified over the pixel. Grouped so, with the lobe read at four points of each
/// piece rather than at its centre, the suite's image took 0.28-0.42 of its time at 128x128,
/// errors moving by -3.8% to +0.7%.
pub(super) struct GlossySamples {
    input: u32,
    /// The deepest patch along the samples' path that the view's eye links may hang from.
    key: PatchKey,
    /// The first sample's coordinates on its polygon, which lead down to `key`.
    uv: Vec2,
    normal: Vec3,
    point_sum: Vec3,
    shading_sum: Vec3,
    /// Each sample's index in the pixel and its offset point.
    samples: Vec<(u32, Vec3)>,
}

impl GlossySamples {
    /// Add sample `s` (offset point `xs`) at `sp` to the group of its eye patch in `groups`;
    /// nothing when the surface there is not glossy or the view has no eye links.
    pub(super) fn add(
        groups: &mut Vec<GlossySamples>,
        scene: &Scene,
        view: &View,
        sp: &SurfacePoint,
        s: u32,
        xs: Vec3,
    ) {
        let poly = &scene.polygons[sp.input as usize];
        if !scene.material_of(poly).is_glossy() || view.by_patch.is_empty() {
            return;
        }
        let tri = poly.is_triangle();
        let (mut key, mut uv) = (PatchKey::root(sp.input), sp.uv);
        while view.eye_patches.contains_key(&key) && key.depth < crate::geometry::patch::MAX_DEPTH {
            let (c, local) = locate_child(tri, uv);
            key = key.child(c);
            uv = local;
        }
        match groups.iter_mut().find(|g| g.key == key) {
            Some(g) => {
                g.point_sum += sp.point;
                g.shading_sum += sp.shading;
                g.samples.push((s, xs));
            }
            None => groups.push(GlossySamples {
                input: sp.input,
                key,
                uv: sp.uv,
                normal: sp.normal,
                point_sum: sp.point,
                shading_sum: sp.shading,
                samples: vec![(s, xs)],
            }),
        }
    }

    /// The polygon the samples lie on.
    pub(super) fn input(&self) -> u32 {
        self.input
    }
}

/// The glossy part of the radiance toward the eye of the samples `g`, as terms weighted by
/// their count.
pub(super) fn glossy_terms(
    solved: Shading<'_>,
    view: &View,
    eye: Vec3,
    g: &GlossySamples,
    shadows: &mut PixelShadows<'_>,
    detail_share: f32,
    terms: &mut Vec<Term>,
) {
    let Shading { scene, tracer, h } = solved;
    let eps = tracer.epsilon();
    let count = g.samples.len() as f32;
    let centroid = g.point_sum / count;
    let x = centroid + g.normal * eps;
    let shading = g.shading_sum.normalize_or(g.normal);
    // The eye triples into the reflector's patches along the path to the point. Each is
    // evaluated with this pixel's own eye direction and the material's exponent: band limiting
    // (section 4.3) stands in for a lobe the mesh cannot resolve, which the view, evaluated per
    // pixel with the source split where near, does not need.
    let mat = scene.material_of(&scene.polygons[g.input as usize]);
    let wr = (eye - centroid).normalize_or_zero();
    let gp = GlossyPoint::new(h, x, shading, wr, (mat.exponent, mat.theta_bound));
    let tri = scene.polygons[g.input as usize].is_triangle();
    let mut key = PatchKey::root(g.input);
    let mut uv = g.uv;
    loop {
        if let Some(&(s, e)) = view.by_patch.get(&key) {
            for l in &view.links[s as usize..e as usize] {
                let src = match l.src {
                    EyeSource::Patch(g) => g,
                    EyeSource::Cluster(slot) => {
                        if let Some(t) = gp.cluster(&view.cluster_sources, slot, l.vis) {
                            terms.push(Term {
                                src: slot,
                                node: u32::MAX,
                                kind: TermKind::Cluster,
                                w: mat.specular * (count * t),
                            });
                        }
                        continue;
                    }
                };
                let src = &src;
                // A glossy source's radiance toward this reflector is its interaction's, which
                // its finer patches do not hold: only a Lambertian source is descended.
                let in_h = l.src_node == u32::MAX && h.patches[l.src_idx as usize].geom.key == src.key;
                let first = terms.len();
                // Pieces of a cut element, by element: their transport and its centroid.
                let mut exact: Vec<(u32, f32, Vec3)> = Vec::new();
                gp.pieces(src, (l.src_idx, in_h, false), (0, 0), &mut |idx, t, point| {
                    if t > 0.0 {
                        match point {
                            Some(y) => match exact.iter_mut().find(|e| e.0 == idx) {
                                Some(e) => {
                                    e.1 += t;
                                    e.2 += y * t;
                                }
                                None => exact.push((idx, t, y * t)),
                            },
                            None => terms.push(Term::radiance(idx, l.src_node, mat.specular * (count * t))),
                        }
                    }
                });
                // Each cut element is evaluated once, at the centroid of what the lobe sees of
                // it in front of the plane.
                for (idx, t, ty) in exact {
                    let ny = h.patches[idx as usize].geom.normal;
                    let y = ty / t + ny * eps;
                    let w = mat.specular * (count * t);
                    let mut shadow = shadows.sampler(g.samples[0].0);
                    element_terms(solved, idx, (y, ny), &mut shadow, detail_share, w, terms);
                }
                if terms.len() > first && l.vis < 1.0 {
                    let mut v = 0.0;
                    for &(s, xs) in &g.samples {
                        v += shadows.sampler(s).visible_fraction(tracer, xs, g.normal, src);
                    }
                    let v = v / count;
                    if v <= 0.0 {
                        terms.truncate(first);
                    } else {
                        for t in &mut terms[first..] {
                            t.w *= v;
                        }
                    }
                }
            }
        }
        if key == g.key {
            break;
        }
        let (c, local) = locate_child(tri, uv);
        key = key.child(c);
        uv = local;
    }
}
