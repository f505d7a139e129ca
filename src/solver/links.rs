//! What refinement hands to assembly: links named by patch key or cluster, and the prior a
//! second refinement pass reads from a first solution. Data flows one way, refine -> assemble
//! -> gather; the prior is a plain table, so refinement never reads a whole `Hierarchy`.

use glam::Vec3;

use crate::geometry::PatchKey;
use crate::rgb::Rgb;

/// One end of a link: a cluster of input polygons (an index into the cluster tree), or a patch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum End {
    /// A cluster of the cluster tree.
    Cluster(u32),
    /// A patch of one input polygon's quadtree.
    Patch(PatchKey),
}

/// A link for a Lambertian receiver: `dst` gathers `ρd F_dst,src` times the radiance of `src`
/// toward it (`R_kji = ρ_j F_ji`, independent of k).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffuseLink {
    /// Source patch `i`.
    pub src: PatchKey,
    /// Receiving patch `j`.
    pub dst: PatchKey,
    /// `F_ji` times the visible fraction.
    pub ff: f32,
    /// Visible fraction between the two patches.
    pub vis: f32,
}

/// A link with a cluster at one end or both (Sillion 1995's cluster links, with exact member
/// cosines): the source sends its radiant intensity toward `dir`, `I(dir) = Σ_m L_m A_m
/// max(0, n_m · dir)` over its members (for a patch, its own `L A max(0, n · dir)`), and every
/// member `p` of the receiver gathers the irradiance `g I(dir) max(0, -n_p · dir)`, which its
/// reflectance turns into radiance `ρ_p E / π`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterLink {
    /// The sending end.
    pub src: End,
    /// The receiving end.
    pub dst: End,
    /// Unit direction from the source's centroid to the receiver's.
    pub dir: Vec3,
    /// Visible fraction over the squared distance between the centroids.
    pub g: f32,
}

/// Normal directions a near link tells apart at its receiver: the six half-axes, by the
/// normal's largest component (see [`normal_bin`]).
pub const NORMAL_BINS: usize = 6;

/// The bin of normal `n` among [`NORMAL_BINS`]: `2 i` for `+axis i`, `2 i + 1` for `-axis i`,
/// `i` the axis of `n`'s largest component.
pub fn normal_bin(n: Vec3) -> usize {
    let a = n.abs();
    let axis = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    2 * axis + usize::from(n[axis] < 0.0)
}

/// A link between ends too near for one direction and distance to stand for the pair (and too
/// small to split): the source sends its mean radiance toward the receiver, `I(dir) / P(dir)`
/// with `P` its projected area, and every member `p` of the receiver gathers the irradiance
/// `g I(dir) f[bin(n_p)]`, `g = π / P(dir)`: `π L F` with `F` the mean form factor to the source
/// of the receiver's members whose normals fall in that bin, sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NearLink {
    /// The sending end.
    pub src: End,
    /// The receiving end.
    pub dst: End,
    /// Mean direction of the light, source to receiver.
    pub dir: Vec3,
    /// `π` over the source's projected area toward `dir`.
    pub g: f32,
    /// Mean form factor to the source by the receiving member's normal bin.
    pub f: [f32; NORMAL_BINS],
}

/// A linked triple `(ij, jk)` through glossy reflector `j`: interaction `jk` gathers
/// `R_kji = π F_ji S_kji` (glossy lobe only) times the radiance of `i` toward `j`, or from a
/// cluster `i`, `ρs S_kji cos θj v / r²` times its intensity toward `j`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TripleLink {
    /// Source `i`: a patch, or a cluster.
    pub src: End,
    /// Reflector patch `j`.
    pub j: PatchKey,
    /// Receiver `k`, a patch or a cluster; `None` is the eye.
    pub k: Option<End>,
    /// Unit direction from the source's centroid to the reflector's centre, along which a
    /// cluster source's intensity is read.
    pub dir: Vec3,
    /// Area reflectance `R_kji` per channel; from a cluster source, the factor of its
    /// intensity toward `dir` instead (`ρs S cos θj v / r²`).
    pub r: Rgb,
    /// Exponent after band limiting (section 4.3).
    pub alpha: f32,
    /// Visible fraction between `i` and `j`.
    pub vis: f32,
}

/// What a second refinement pass knows of a first solution: per patch of it, the largest
/// channel of its direction-independent radiance and how much that varies over its elements
/// (max - min), looked up by key at the deepest patch of the first hierarchy that contains it.
#[derive(Clone, Debug, Default)]
pub struct PriorRadiance {
    /// Root patch of each input polygon.
    pub roots: Vec<u32>,
    /// Children of each patch (`u32::MAX` for a leaf).
    pub children: Vec<[u32; 4]>,
    /// Largest channel of each patch's radiance.
    pub radiance: Vec<f32>,
    /// Max - min of that over each patch's elements.
    pub spread: Vec<f32>,
}

impl PriorRadiance {
    /// Radiance and spread of the deepest known patch holding `key`; the spread is zero when
    /// that patch is coarser than `key` (the first solution says nothing finer).
    pub fn lookup(&self, key: PatchKey) -> (f32, f32) {
        let mut p = self.roots[key.input as usize];
        let mut depth = 0;
        while depth < key.depth && self.children[p as usize][0] != u32::MAX {
            depth += 1;
            p = self.children[p as usize][key.child_at(depth) as usize];
        }
        let spread = if depth < key.depth { 0.0 } else { self.spread[p as usize] };
        (self.radiance[p as usize], spread)
    }
}

/// Everything one refinement makes.
#[derive(Clone, Debug, Default)]
pub struct Refined {
    /// Links between two patches into Lambertian receivers.
    pub diffuse: Vec<DiffuseLink>,
    /// Links with a cluster at one end or both into Lambertian receivers.
    pub cluster: Vec<ClusterLink>,
    /// Links between near ends too small to split, into Lambertian receivers.
    pub near: Vec<NearLink>,
    /// Triples through glossy reflectors, in parts as refined (one per reflector and
    /// receiver): joined they would be held twice at the peak, and they can run to hundreds
    /// of MB.
    pub triples: Vec<Vec<TripleLink>>,
    /// Leaves of the receivers the sky's varying visibility splits.
    pub sky: Vec<PatchKey>,
    /// The radiance weight of each input polygon that refinement used (at unit emission).
    pub weights: Vec<f32>,
}
