//! The glossy part of a pixel: the transport toward the eye through one reflector point from
//! an eye link's source, read finer or split where the lobe resolves the source.

use std::f32::consts::PI;

use glam::Vec3;

use super::eye::{EyeSource, View};
use super::view::{element_terms, ShadowSampler, SurfacePoint, Term, TermKind};
use crate::brdf::{band_limited_exponent, glossy_lobe};
use crate::geometry::form_factor::{form_factor_disk, form_factor_point_polygon};
use crate::geometry::patch::locate_child;
use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::scene::Scene;
use crate::solver::Hierarchy;

/// Form factor from a differential area at `x` to patch `src`: the exact polygon formula where
/// the patch is near, the disk estimate where it is far enough for the two to agree to 0.1%.
pub(super) fn point_form_factor(x: Vec3, n: Vec3, src: &PatchGeom) -> f32 {
    let d2 = (src.center - x).length_squared();
    if src.radius * src.radius < 2e-3 * d2 {
        form_factor_disk(x, n, src.center, src.normal, src.area)
    } else {
        form_factor_point_polygon(x, n, src.vertices(), src.normal)
    }
}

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
    /// Half-angle at half maximum of the lobe in the half vector, doubled for the incidence.
    lobe: f32,
}

/// Levels of the hierarchy below an eye link's source that a pixel descends to read the
/// radiance of the part the lobe sees.
const SOURCE_DESCENT: u32 = 4;

/// Geometric splits of a source piece the lobe resolves, below the hierarchy's elements.
const SOURCE_SPLITS: u32 = 3;

/// A source piece wider (in bounding angle) than this share of the lobe is resolved by it: the
/// pixel reads its finer elements, or splits it. At 1 the α = 500 cube top of cube-slabs showed
/// stripes where the lobe swept across piece centres.
const RESOLVED_FRACTION: f32 = 0.5;

impl<'h> GlossyPoint<'h> {
    fn new(h: &'h Hierarchy, x: Vec3, n: Vec3, wr: Vec3, alpha: f32, theta_bound: f32) -> GlossyPoint<'h> {
        let lobe = 2.0 * 0.5f32.powf(1.0 / alpha.max(1e-3)).clamp(-1.0, 1.0).acos();
        GlossyPoint { h, x, n, wr, alpha, theta_bound, lobe }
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
        let size = (src.radius / dist).min(1.0).asin();
        let mirror = 2.0 * self.n.dot(self.wr) * self.n - self.wr;
        let off = mirror.dot(d / dist).clamp(-1.0, 1.0).acos();
        // A piece whose bounding sphere holds the point surrounds it: its centre's direction
        // says nothing (the floor piece a slab stands in, seen from the slab's foot).
        if src.radius < dist && off > size + 4.0 * self.lobe {
            return;
        }
        let patch = &self.h.patches[idx as usize];
        let straddles = self.straddles(src);
        if in_h
            && !patch.is_leaf()
            && descent < SOURCE_DESCENT
            && (size > RESOLVED_FRACTION * self.lobe || straddles)
        {
            for &c in &patch.children {
                self.pieces(&self.h.patches[c as usize].geom, (c, true, false), (descent + 1, splits), out);
            }
            return;
        }
        // An element the reflector's plane cuts is mostly what the point cannot see (the floor
        // under a slab standing on it, in the slab's shadow): its average radiance is not what
        // the reflection shows. Its pieces in front are evaluated at their own points.
        let exact = exact || (in_h && patch.is_leaf() && straddles);
        if (size > RESOLVED_FRACTION * self.lobe || (exact && straddles)) && splits < SOURCE_SPLITS {
            for c in src.children() {
                self.pieces(&c, (idx, false, exact), (descent, splits + 1), out);
            }
            return;
        }
        let f = point_form_factor(self.x, self.n, src);
        if f <= 0.0 {
            return;
        }
        let alpha = if size > RESOLVED_FRACTION * self.lobe {
            band_limited_exponent(self.alpha, 0.5 * size)
        } else {
            self.alpha
        };
        let point = exact.then(|| self.front_point(src));
        out(idx, PI * f * glossy_lobe(self.n, d / dist, self.wr, alpha, self.theta_bound), point);
    }
}

/// The glossy part of the radiance toward the eye at surface point `sp`, as terms.
#[allow(clippy::too_many_arguments)]
pub(super) fn glossy_terms(
    scene: &Scene,
    tracer: &Tracer,
    h: &Hierarchy,
    view: &View,
    eye: Vec3,
    sp: &SurfacePoint,
    shadow: &mut ShadowSampler<'_>,
    detail_share: f32,
    terms: &mut Vec<Term>,
) {
    let eps = tracer.epsilon();
    let x = sp.point + sp.normal * eps;
    // Glossy part: the eye triples into the reflector's patches along the path to the point.
    // Each is evaluated with this pixel's own eye direction and the material's exponent: band
    // limiting (section 4.3) stands in for a lobe the mesh cannot resolve, which the view,
    // evaluated per pixel with the source split where near, does not need.
    let mat = scene.material_of(&scene.polygons[sp.input as usize]);
    if mat.is_glossy() && !view.by_patch.is_empty() {
        let wr = (eye - sp.point).normalize_or_zero();
        let gp = GlossyPoint::new(h, x, sp.shading, wr, mat.exponent, mat.theta_bound);
        let tri = scene.polygons[sp.input as usize].is_triangle();
        let mut key = PatchKey::root(sp.input);
        let mut uv = sp.uv;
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
                                    w: mat.specular * t,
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
                                None => terms.push(Term::radiance(idx, l.src_node, mat.specular * t)),
                            }
                        }
                    });
                    // Each cut element is evaluated once, at the centroid of what the lobe sees of
                    // it in front of the plane.
                    for (idx, t, ty) in exact {
                        let ny = h.patches[idx as usize].geom.normal;
                        let y = ty / t + ny * eps;
                        let w = mat.specular * t;
                        element_terms(h, tracer, idx, (y, ny), shadow, detail_share, w, terms);
                    }
                    if terms.len() > first && l.vis < 1.0 {
                        let v = shadow.visible_fraction(tracer, x, sp.normal, src);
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
            if !view.eye_patches.contains_key(&key) || key.depth >= crate::geometry::patch::MAX_DEPTH {
                break;
            }
            let (c, local) = locate_child(tri, uv);
            key = key.child(c);
            uv = local;
        }
    }
}
