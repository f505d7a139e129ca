//! Gathering over cluster links (Sillion 1995, with each member's own cosine): a source sends
//! its radiant intensity toward the link's direction, `I(d) = Σ_m L_m A_m max(0, n_m · d)`, a
//! receiver hands the irradiance `g I(d) max(0, -n_p · d)` to each member `p`.
//!
//! Both sums are exact in the members' cosines at the cost of walking only the members whose
//! normals the cone tests cannot place on one side of `d`: where a cluster's normal cone lies
//! wholly in front of `d`, `Σ_m L_m A_m (n_m · d) = V · d` with `V = Σ_m L_m A_m n_m`, a vector
//! per channel pulled up the tree once per gather; where it lies wholly behind, nothing. On the
//! receiving side a cluster wholly facing the link takes it as one vector `K (-d)` that its
//! members dot with their normals, pushed down the tree once per gather.

use glam::Vec3;
use rayon::prelude::*;

use super::hierarchy::{Hierarchy, Member, NONE};
use super::links::{normal_bin, NORMAL_BINS};
use crate::geometry::cluster::{Child, Facing};
use crate::rgb::Rgb;

/// A vector per colour channel (`Σ L A n` of a source, `Σ K (-d)` of a receiver), stored as one
/// colour per axis so that a dot product with a direction is a colour.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColourVector {
    x: Rgb,
    y: Rgb,
    z: Rgb,
}

impl ColourVector {
    fn along(c: Rgb, d: Vec3) -> ColourVector {
        ColourVector { x: c * d.x, y: c * d.y, z: c * d.z }
    }

    fn dot(&self, d: Vec3) -> Rgb {
        self.x * d.x + self.y * d.y + self.z * d.z
    }

    fn add(&mut self, o: &ColourVector) {
        self.x += o.x;
        self.y += o.y;
        self.z += o.z;
    }
}

/// The flux vectors of a cluster's members by normal bin.
#[derive(Clone, Copy, Debug, Default)]
pub struct BinnedFlux([ColourVector; NORMAL_BINS]);

/// What receives the light a source sends: a Lambertian surface (which takes a sampled
/// emitter's direct light elsewhere, see [`Hierarchy::linked_radiance`]) or a glossy reflector
/// (which takes all of it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Carrier {
    /// Links into Lambertian receivers.
    Lambertian,
    /// Triples through glossy reflectors, and the view's glossy sources.
    Glossy,
}

/// Clusters of at most this many members whose normal cone straddles a link's direction sum
/// their members' intensities one by one; larger ones by normal bin.
const EXACT_MEMBERS: u32 = 8;

/// Members of a cluster nearer the leaves than this are summed one by one on a parallel branch.
const PARALLEL_MEMBERS: u32 = 2048;

impl Hierarchy {
    /// `V_b = Σ_m L_m A_m n_m` of every cluster over its members of each normal bin, under the
    /// current radiances (children after parents in the arena, so one pass from the end).
    pub(super) fn cluster_flux(&self, carrier: Carrier) -> Vec<BinnedFlux> {
        let tree = &self.clusters;
        let mut v = vec![BinnedFlux::default(); tree.nodes.len()];
        for c in (0..tree.nodes.len()).rev() {
            let mut sum = BinnedFlux::default();
            for ch in tree.nodes[c].children {
                match ch {
                    Child::Cluster(d) => {
                        for (a, b) in sum.0.iter_mut().zip(&v[d as usize].0) {
                            a.add(b);
                        }
                    }
                    Child::Input(p) => {
                        let patch = &self.patches[self.roots[p as usize] as usize];
                        let n = patch.geom.normal;
                        // A glossy member sends its mean glossy radiance over its receivers too:
                        // which way it goes is resolved only by links of its own.
                        let glossy = self.glossy_root(p).map_or(Rgb::BLACK, |r| self.nodes[r as usize].l);
                        let root = self.roots[p as usize];
                        let own = match carrier {
                            Carrier::Lambertian => patch.b - self.sampled_emission(root),
                            Carrier::Glossy => patch.b,
                        };
                        sum.0[normal_bin(n)].add(&ColourVector::along((own + glossy) * patch.geom.area, n));
                    }
                }
            }
            v[c] = sum;
        }
        v
    }

    /// Radiant intensity of `src` toward `d` (unit): a patch's radiance toward the receiver
    /// (with its interaction `node`'s glossy part, when it has one) times its projected area; a
    /// cluster's from its members' direction-independent radiance.
    pub(super) fn intensity(
        &self,
        flux: &[BinnedFlux],
        src: Member,
        node: u32,
        d: Vec3,
        carrier: Carrier,
    ) -> Rgb {
        match src {
            Member::Patch(p) => {
                let g = &self.patches[p as usize].geom;
                let radiance = match carrier {
                    Carrier::Lambertian => self.linked_radiance(p, node),
                    Carrier::Glossy => self.source_radiance(p, node),
                };
                radiance * (g.area * g.normal.dot(d).max(0.0))
            }
            Member::Cluster(c) => self.cluster_intensity(flux, Child::Cluster(c), d, carrier),
        }
    }

    /// The intensities of clusters toward directions, `(cluster, unit direction)` each, under
    /// the current radiances, as glossy reflectors receive them (the view's cluster sources).
    pub fn cluster_intensities(&self, sources: &[(u32, Vec3)]) -> Vec<Rgb> {
        if sources.is_empty() {
            return Vec::new();
        }
        let flux = self.cluster_flux(Carrier::Glossy);
        sources
            .iter()
            .map(|&(c, d)| self.intensity(&flux, Member::Cluster(c), NONE, d, Carrier::Glossy))
            .collect()
    }

    /// Exact in the members' cosines where the normal cones place them (wholly in front of `d`
    /// or wholly behind), and member by member in clusters of at most [`EXACT_MEMBERS`]; a
    /// larger cluster whose cone straddles `d`'s terminator sums its normal bins, each as one
    /// vector (exact for every bin whose members all face `d` or all face away).
    fn cluster_intensity(&self, flux: &[BinnedFlux], node: Child, d: Vec3, carrier: Carrier) -> Rgb {
        match node {
            Child::Input(p) => self.intensity(flux, Member::Patch(self.roots[p as usize]), NONE, d, carrier),
            Child::Cluster(c) => {
                let n = &self.clusters.nodes[c as usize];
                match n.normals.facing(d) {
                    Facing::All => flux[c as usize].0.iter().map(|v| v.dot(d)).sum(),
                    Facing::None => Rgb::BLACK,
                    Facing::Some if n.count <= EXACT_MEMBERS => {
                        n.children.iter().map(|&ch| self.cluster_intensity(flux, ch, d, carrier)).sum()
                    }
                    Facing::Some => flux[c as usize].0.iter().map(|v| v.dot(d).non_negative()).sum(),
                }
            }
        }
    }

    /// Per input polygon, true when a cluster or near link reaches it (at one of its patches,
    /// or at a cluster that holds it): its light is then shared among members by their normals
    /// alone, and the view gathers it again at each pixel (see `render::final_gather`). Every
    /// polygon of a scene whose receivers gather by rays (`all`) is.
    pub fn clustered_receivers(&self, all: bool) -> Vec<bool> {
        let tree = &self.clusters;
        let n = self.roots.len();
        let mut out = vec![all; n];
        // Runs of the tree's order that some link reaches, as a difference array.
        let mut runs = vec![0i64; tree.order.len() + 1];
        let dsts = self.clinks.iter().map(|l| l.dst).chain(self.nlinks.iter().map(|l| l.dst));
        for dst in dsts {
            match dst {
                Member::Patch(p) => out[self.patches[p as usize].geom.key.input as usize] = true,
                Member::Cluster(c) => {
                    let node = &tree.nodes[c as usize];
                    runs[node.first as usize] += 1;
                    runs[(node.first + node.count) as usize] -= 1;
                }
            }
        }
        let mut depth = 0i64;
        for (at, &input) in tree.order.iter().enumerate() {
            depth += runs[at];
            if depth > 0 {
                out[input as usize] = true;
            }
        }
        out
    }

    /// One gather over the cluster and near links: the radiance each patch receives through
    /// them (`ρ_d E / π`), indexed like the patch arena; zero where none arrives.
    pub(super) fn gather_clusters(&self, flux: &[BinnedFlux]) -> Vec<Rgb> {
        let mut out = vec![Rgb::BLACK; self.patches.len()];
        if self.clinks.is_empty() && self.nlinks.is_empty() {
            return out;
        }
        // What each link carries: K = g I(d).
        let far: Vec<Rgb> = self
            .clinks
            .par_iter()
            .with_min_len(64)
            .map(|l| self.intensity(flux, l.src, l.src_node, l.dir, Carrier::Lambertian) * l.g)
            .collect();
        let near: Vec<Rgb> = self
            .nlinks
            .par_iter()
            .with_min_len(64)
            .map(|l| self.intensity(flux, l.src, l.src_node, l.dir, Carrier::Lambertian) * l.g)
            .collect();
        let reflect = |out: &mut [Rgb], p: usize, e: Rgb| {
            let input = self.patches[p].geom.key.input as usize;
            out[p] += e * self.rho_d[input] * std::f32::consts::FRAC_1_PI;
        };
        let far_split = self.clinks.partition_point(|l| matches!(l.dst, Member::Patch(_)));
        for (l, k) in self.clinks[..far_split].iter().zip(&far) {
            let Member::Patch(p) = l.dst else { continue };
            let n = self.patches[p as usize].geom.normal;
            reflect(&mut out, p as usize, *k * (-n.dot(l.dir)).max(0.0));
        }
        let near_split = self.nlinks.partition_point(|l| matches!(l.dst, Member::Patch(_)));
        for (l, k) in self.nlinks[..near_split].iter().zip(&near) {
            let Member::Patch(p) = l.dst else { continue };
            let n = self.patches[p as usize].geom.normal;
            reflect(&mut out, p as usize, *k * l.f[normal_bin(n)]);
        }
        if far_split == self.clinks.len() && near_split == self.nlinks.len() {
            return out;
        }
        // Links into each cluster: far ones as (K, d), by cluster; near ones summed by bin.
        let tree = &self.clusters;
        let mut start = vec![0u32; tree.nodes.len() + 1];
        for l in &self.clinks[far_split..] {
            if let Member::Cluster(c) = l.dst {
                start[c as usize + 1] += 1;
            }
        }
        for c in 0..tree.nodes.len() {
            start[c + 1] += start[c];
        }
        let incoming: Vec<(Rgb, Vec3)> =
            self.clinks[far_split..].iter().zip(&far[far_split..]).map(|(l, k)| (*k, l.dir)).collect();
        let mut uniform = vec![
            [Rgb::BLACK; NORMAL_BINS];
            if near_split < self.nlinks.len() { tree.nodes.len() } else { 0 }
        ];
        for (l, k) in self.nlinks[near_split..].iter().zip(&near[near_split..]) {
            if let Member::Cluster(c) = l.dst {
                for (u, f) in uniform[c as usize].iter_mut().zip(&l.f) {
                    *u += *k * *f;
                }
            }
        }
        // Irradiance of each input, by its position in the tree's order.
        let mut irradiance = vec![Rgb::BLACK; tree.order.len()];
        let push = Push { h: self, start: &start, incoming: &incoming, uniform: &uniform };
        push.walk(0, Received::default(), Vec::new(), &mut irradiance);
        for (at, e) in irradiance.into_iter().enumerate() {
            if !e.is_black() {
                reflect(&mut out, self.roots[tree.order[at] as usize] as usize, e);
            }
        }
        out
    }
}

/// What a cluster's ancestors hand down: far links some ancestor wholly faced, as one
/// `Σ K (-d)`, and near links' irradiance by normal bin.
#[derive(Clone, Copy, Debug, Default)]
struct Received {
    taken: ColourVector,
    uniform: [Rgb; NORMAL_BINS],
}

/// The push of cluster links down the tree.
struct Push<'h> {
    h: &'h Hierarchy,
    /// `incoming[start[c]..start[c + 1]]` arrive at cluster `c`.
    start: &'h [u32],
    incoming: &'h [(Rgb, Vec3)],
    /// Near links' irradiance arriving at each cluster, by normal bin (empty when none do).
    uniform: &'h [[Rgb; NORMAL_BINS]],
}

impl Push<'_> {
    /// Hand cluster `c` its own links and those its ancestors could not place (`inherited`,
    /// each `(K, d)`), with what its ancestors' links gave every member (`got`). `irradiance`
    /// covers `c`'s members in tree order.
    fn walk(&self, c: u32, mut got: Received, inherited: Vec<(Rgb, Vec3)>, irradiance: &mut [Rgb]) {
        let node = &self.h.clusters.nodes[c as usize];
        if let Some(u) = self.uniform.get(c as usize) {
            for (a, b) in got.uniform.iter_mut().zip(u) {
                *a += *b;
            }
        }
        let own = &self.incoming[self.start[c as usize] as usize..self.start[c as usize + 1] as usize];
        let mut pending = Vec::with_capacity(inherited.len() + own.len());
        for &(k, d) in inherited.iter().chain(own) {
            match node.normals.facing(-d) {
                Facing::All => got.taken.add(&ColourVector::along(k, -d)),
                Facing::None => {}
                Facing::Some => pending.push((k, d)),
            }
        }
        // The two halves cover consecutive runs of the members.
        let sizes = node.children.map(|ch| match ch {
            Child::Cluster(d) => self.h.clusters.nodes[d as usize].count as usize,
            Child::Input(_) => 1,
        });
        let (left, right) = irradiance.split_at_mut(sizes[0]);
        let go = |ch: Child, part: &mut [Rgb], pending: Vec<(Rgb, Vec3)>| match ch {
            Child::Cluster(d) => self.walk(d, got, pending, part),
            Child::Input(p) => {
                let n = self.h.patches[self.h.roots[p as usize] as usize].geom.normal;
                let mut e = got.taken.dot(n) + got.uniform[normal_bin(n)];
                for &(k, d) in &pending {
                    e += k * (-n.dot(d)).max(0.0);
                }
                part[0] += e;
            }
        };
        let [a, b] = node.children;
        if node.count > PARALLEL_MEMBERS {
            let copy = pending.clone();
            rayon::join(|| go(a, left, copy), || go(b, right, pending));
        } else {
            go(a, left, pending.clone());
            go(b, right, pending);
        }
    }
}
