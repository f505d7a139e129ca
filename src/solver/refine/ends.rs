//! One end of a link, a cluster or a patch, as refinement reads it: its bounds, its members,
//! points sampled over its surface, and visibility estimates between two ends.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use super::RefineContext;
use crate::geometry::cluster::Child;
use crate::geometry::cone::Cone;
use crate::geometry::patch::{locate_child, polygon_uv};
use crate::geometry::{PatchGeom, PatchKey};
use crate::sampling::{hash_words, Rng};
use crate::solver::gather_cluster::Carrier;
use crate::solver::links::End;

/// What the cluster bounds read of each cluster, over its members.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ClusterInfo {
    /// Some member emits or reflects.
    pub sends: bool,
    /// Largest Lambertian reflectance (max channel) of a member.
    pub rho_d: f32,
    /// Largest estimated outgoing radiance of a member (the refinement's source weight).
    pub weight: f32,
    /// Smallest estimated outgoing radiance of a member.
    pub weight_lo: f32,
    /// Largest total reflectance (max channel of `ρd + ρs`, at most 1) of a member.
    pub rho: f32,
}

/// Geometry and bounds of one end, as the cluster bounds read them.
pub(super) struct EndView {
    pub(super) center: Vec3,
    pub(super) radius: f32,
    pub(super) centroid: Vec3,
    pub(super) area: f32,
    pub(super) normals: Cone,
    pub(super) lo: Vec3,
    pub(super) hi: Vec3,
    pub(super) sends: bool,
    pub(super) rho_d: f32,
    pub(super) rho: f32,
    pub(super) weight: f32,
    pub(super) spread: f32,
    /// The patch's plane, when the end is a patch.
    pub(super) plane: Option<(Vec3, Vec3)>,
}

/// The eight corners of a box.
pub(super) fn box_corners(lo: Vec3, hi: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// A cosine-distributed unit direction about `n` from two uniform numbers.
pub(super) fn cosine_direction(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let (t, b) = n.any_orthonormal_pair();
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize_or(n)
}

/// The ends a cluster's child names.
pub(super) fn child_end(c: Child) -> End {
    match c {
        Child::Cluster(d) => End::Cluster(d),
        Child::Input(p) => End::Patch(PatchKey::root(p)),
    }
}

/// An upper bound on the form factor from any point at `gap` or more from the bounding sphere
/// (radius `radius`) of a source of area `area`: its members summed as if each faced the point
/// from the sphere's surface, `A / (π gap²)`, and the sphere itself, whose form factor from a
/// point at distance `x` from its centre is at most `(radius / x)²` (nothing inside it covers
/// more of the point's hemisphere); never over 1.
pub(super) fn sphere_form_factor_bound(area: f32, radius: f32, gap: f32) -> f32 {
    let nearest = (gap + radius).max(f32::MIN_POSITIVE);
    let by_area = area / (PI * gap.max(0.0).powi(2)).max(f32::MIN_POSITIVE);
    by_area.min((radius / nearest).powi(2)).min(1.0)
}

/// The fraction of a cluster interaction's form-factor bound that is in doubt, for ends whose
/// bounding spheres' radii sum to `radii` at centres `dist` apart: `min(1, 2 radii / dist)`, the
/// relative change of `1 / r²` across the spheres (docs/CLUSTERING.md).
pub(super) fn cluster_form_factor_doubt(radii: f32, dist: f32) -> f32 {
    (2.0 * (radii / dist)).min(1.0)
}

/// True when some normal of `normals` has a positive dot product with some direction of `dirs`.
pub(super) fn can_face(normals: &Cone, dirs: &Cone) -> bool {
    if normals.half_angle >= PI || dirs.half_angle >= PI {
        return true;
    }
    let a = normals.axis.dot(dirs.axis).clamp(-1.0, 1.0).acos();
    a < 0.5 * PI + normals.half_angle + dirs.half_angle
}

impl RefineContext<'_> {
    /// Per cluster, children before parents, what the bounds read of its members as sources
    /// toward what `carrier` names.
    pub(super) fn cluster_infos(&self, carrier: Carrier) -> Vec<ClusterInfo> {
        let tree = self.tree;
        let mut out = vec![ClusterInfo::default(); tree.nodes.len()];
        for c in (0..tree.nodes.len()).rev() {
            let mut info =
                ClusterInfo { weight_lo: f32::INFINITY, weight: f32::NEG_INFINITY, ..ClusterInfo::default() };
            for ch in tree.nodes[c].children {
                let part = match ch {
                    Child::Cluster(d) => out[d as usize],
                    Child::Input(p) => {
                        let w = self.estimate_for(PatchKey::root(p), carrier).0;
                        let i = &self.inputs[p as usize];
                        ClusterInfo {
                            sends: self.can_send(p as usize, carrier),
                            rho_d: i.rho_d.max_channel(),
                            weight: w,
                            weight_lo: w,
                            rho: (i.rho_d + i.rho_s).max_channel().min(1.0),
                        }
                    }
                };
                info.sends |= part.sends;
                info.rho_d = info.rho_d.max(part.rho_d);
                info.weight = info.weight.max(part.weight);
                info.weight_lo = info.weight_lo.min(part.weight_lo);
                info.rho = info.rho.max(part.rho);
            }
            out[c] = info;
        }
        out
    }

    pub(super) fn patch_geom(&self, key: PatchKey) -> PatchGeom {
        let root = &self.inputs[key.input as usize].root;
        if key.depth == 0 {
            *root
        } else {
            PatchGeom::of_key(key, &self.scene.polygons[key.input as usize])
        }
    }

    /// End `end` as a source toward what `carrier` names (whose bounds `clusters` hold) or
    /// as a receiver.
    pub(super) fn end_view(&self, clusters: &[ClusterInfo], end: End, carrier: Carrier) -> EndView {
        match end {
            End::Cluster(c) => {
                let n = &self.tree.nodes[c as usize];
                let info = &clusters[c as usize];
                EndView {
                    center: n.center,
                    radius: n.radius,
                    centroid: n.centroid,
                    area: n.area,
                    normals: n.normals.cone(),
                    lo: n.lo,
                    hi: n.hi,
                    sends: info.sends,
                    rho_d: info.rho_d,
                    rho: info.rho,
                    weight: info.weight,
                    spread: if self.prior.is_some() { info.weight - info.weight_lo } else { 0.0 },
                    plane: None,
                }
            }
            End::Patch(key) => {
                let g = self.patch_geom(key);
                let (lo, hi) = g
                    .vertices()
                    .iter()
                    .fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), v| {
                        (lo.min(*v), hi.max(*v))
                    });
                let input = key.input as usize;
                let (weight, spread) = self.estimate_for(key, carrier);
                EndView {
                    center: g.center,
                    radius: g.radius,
                    centroid: g.center,
                    area: g.area,
                    normals: Cone { axis: g.normal, half_angle: 0.0 },
                    lo,
                    hi,
                    sends: self.can_send(input, carrier),
                    rho_d: self.inputs[input].rho_d.max_channel(),
                    rho: (self.inputs[input].rho_d + self.inputs[input].rho_s).max_channel().min(1.0),
                    weight,
                    spread,
                    plane: Some((g.center, g.normal)),
                }
            }
        }
    }

    /// True when the point `x` of input polygon `p` belongs to end `e`.
    pub(super) fn holds(&self, e: End, p: u32, x: Vec3) -> bool {
        match e {
            End::Cluster(c) => self.tree.holds(c, p),
            End::Patch(key) if key.input == p => {
                let poly = &self.scene.polygons[p as usize];
                let mut uv = polygon_uv(poly, x);
                (1..=key.depth).all(|level| {
                    let (c, local) = locate_child(poly.is_triangle(), uv);
                    uv = local;
                    c == key.child_at(level)
                })
            }
            End::Patch(_) => false,
        }
    }

    /// `Σ A max(0, n · d)` over an end's members.
    pub(super) fn projected_area(&self, e: End, d: Vec3) -> f32 {
        match e {
            End::Cluster(c) => self.tree.projected_area(self.scene, Child::Cluster(c), d),
            End::Patch(key) => {
                let g = self.patch_geom(key);
                g.area * g.normal.dot(d).max(0.0)
            }
        }
    }

    pub(super) fn words(&self, e: End) -> [u64; 2] {
        match e {
            End::Cluster(c) => [0xC105_7E40, u64::from(c)],
            End::Patch(k) => {
                let [a, b] = k.words();
                [a, b ^ (a << 32)]
            }
        }
    }

    pub(super) fn children(&self, e: End) -> Vec<End> {
        match e {
            End::Cluster(c) => self.tree.nodes[c as usize].children.map(child_end).to_vec(),
            End::Patch(key) => (0..4).map(|c| End::Patch(key.child(c))).collect(),
        }
    }

    /// A point and its normal at stratum `(u, uv)` of an end: area-weighted over a cluster's
    /// members, bilinear on a patch.
    pub(super) fn sample(&self, e: End, u: f32, uv: Vec2) -> (Vec3, Vec3) {
        let scene = self.scene;
        match e {
            End::Cluster(c) => {
                let (p, x) = self.tree.sample(scene, c, u, uv);
                (x, scene.polygons[p as usize].normal)
            }
            End::Patch(key) => {
                let g = self.patch_geom(key);
                (g.point(Vec2::new(u, uv.y)), g.normal)
            }
        }
    }

    /// The visible fraction between two ends over `rays` jittered segments whose ends face each
    /// other, and whether too few did face each other for the fraction to mean much.
    pub(super) fn end_visibility(&self, s: End, r: End, rays: u32) -> (f32, bool) {
        let ([s0, s1], [r0, r1]) = (self.words(s), self.words(r));
        let mut rng =
            Rng::new(hash_words(&[self.params.seed, crate::sampling::salt::END_VISIBILITY, s0, s1, r0, r1]));
        let eps = self.eps();
        let (mut seen, mut facing) = (0u32, 0u32);
        for n in 0..rays {
            let u = (n as f32 + rng.next_f32()) / rays as f32;
            let (x, nx) = self.sample(s, u, Vec2::new(rng.next_f32(), rng.next_f32()));
            let (y, ny) = self.sample(r, rng.next_f32(), Vec2::new(rng.next_f32(), rng.next_f32()));
            let d = y - x;
            if nx.dot(d) <= 0.0 || ny.dot(d) >= 0.0 {
                continue;
            }
            facing += 1;
            if self.tracer.visible(x + nx * eps, y + ny * eps) {
                seen += 1;
            }
        }
        let v = if facing == 0 { 0.0 } else { seen as f32 / facing as f32 };
        (v, 4 * facing < rays)
    }
}
