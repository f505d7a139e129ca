//! The refined hierarchy as flat arenas: patches (one quadtree per input polygon), glossy
//! interactions (one tree per reflector/receiver input pair), and the links between them in
//! compressed rows by receiver, ready for gathering; beside them the direct light of the lights
//! that are not surfaces and the rays kept as links, per element. The data and its navigation
//! only: each part of the solver adds its own `impl Hierarchy` (assembly, the interaction trees,
//! direct light, expansion, gathering), so every file takes these types from here.

use std::collections::HashMap;
use std::sync::Arc;

use glam::Vec3;

use super::estimate::Side;
use super::links::{PriorRadiance, NORMAL_BINS};
use crate::geometry::cluster::ClusterTree;
use crate::geometry::{PatchGeom, PatchKey};
use crate::rgb::Rgb;

/// "No index" in the arenas.
pub const NONE: u32 = u32::MAX;

/// A node of a patch quadtree.
#[derive(Clone, Debug)]
pub struct Patch {
    /// Its geometry and name.
    pub geom: PatchGeom,
    /// Parent index, [`NONE`] for a root.
    pub parent: u32,
    /// Child indices, all [`NONE`] for a leaf (element); all four exist otherwise.
    pub children: [u32; 4],
    /// Direction-independent radiance: emission plus the Lambertian part.
    pub b: Rgb,
    /// Radiance gathered in the current iteration.
    pub bg: Rgb,
}

impl Patch {
    /// True for an element (a leaf).
    pub fn is_leaf(&self) -> bool {
        self.children[0] == NONE
    }
}

/// [`Hierarchy::leaf_shares`] of a link whose source is an element.
pub const NO_SHARES: [u16; 4] = [0; 4];

/// A diffuse link in index form.
#[derive(Clone, Copy, Debug)]
pub struct DLink {
    /// Source patch.
    pub src: u32,
    /// Source's glossy interaction toward the receiver, or [`NONE`].
    pub src_node: u32,
    /// Receiving patch.
    pub dst: u32,
    /// Form factor times visibility.
    pub ff: f32,
    /// Visible fraction.
    pub vis: f32,
}

/// A triple link in index form.
#[derive(Clone, Copy, Debug)]
pub struct TLink {
    /// Source patch `i`.
    pub src: u32,
    /// Glossy interaction `ij` of the source, or [`NONE`] when `i` is not glossy.
    pub src_node: u32,
    /// Receiving interaction `jk`.
    pub dst: u32,
    /// Area reflectance `R_kji`.
    pub r: Rgb,
    /// Exponent after band limiting.
    pub alpha: f32,
    /// Visible fraction between `i` and `j`.
    pub vis: f32,
}

/// A triple link from a cluster source in index form: interaction `dst` gathers `r` times the
/// cluster's intensity toward `dir`.
#[derive(Clone, Copy, Debug)]
pub struct CTLink {
    /// The source cluster.
    pub src: u32,
    /// Unit direction from the cluster's centroid to the reflector.
    pub dir: Vec3,
    /// Receiving interaction.
    pub dst: u32,
    /// `ρs S cos θj v / r²` per channel.
    pub r: Rgb,
}

/// One end of a cluster link in index form.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Member {
    /// A cluster of the cluster tree.
    Cluster(u32),
    /// A patch (index into the patch arena).
    Patch(u32),
}

/// A link with a cluster at one end or both, in index form (see `solver::ClusterLink`).
#[derive(Clone, Copy, Debug)]
pub struct CLink {
    /// The sending end.
    pub src: Member,
    /// A glossy source patch's interaction toward the receiver, or [`NONE`].
    pub src_node: u32,
    /// The receiving end.
    pub dst: Member,
    /// Unit direction from the source's centroid to the receiver's.
    pub dir: Vec3,
    /// Visible fraction over the squared distance.
    pub g: f32,
}

/// A near link in index form (see `solver::NearLink`).
#[derive(Clone, Copy, Debug)]
pub struct NLink {
    /// The sending end.
    pub src: Member,
    /// A glossy source patch's interaction toward the receiver, or [`NONE`].
    pub src_node: u32,
    /// The receiving end.
    pub dst: Member,
    /// Mean direction of the light, source to receiver.
    pub dir: Vec3,
    /// `π` over the source's projected area toward `dir`.
    pub g: f32,
    /// Mean form factor to the source by the receiving member's normal bin.
    pub f: [f32; NORMAL_BINS],
}

/// The receiving end of a glossy interaction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    /// A patch (index into the patch arena).
    Patch(u32),
    /// A cluster of the cluster tree.
    Cluster(u32),
    /// The eye.
    Eye,
}

/// A glossy interaction `jk` (section 3): the glossy radiance of patch `from` toward `to`.
#[derive(Clone, Debug)]
pub struct Node {
    /// The reflecting patch `j`.
    pub from: u32,
    /// The receiver `k`.
    pub to: Target,
    /// Parent index, [`NONE`] for a root.
    pub parent: u32,
    /// Children (all [`NONE`] for a leaf), made by splitting `split`; a split cluster has two,
    /// the rest [`NONE`].
    pub children: [u32; 4],
    /// Which end the children split.
    pub split: Side,
    /// Glossy radiance `L` toward `to`.
    pub l: Rgb,
    /// Radiance gathered in the current iteration.
    pub lg: Rgb,
}

impl Node {
    /// True for an interaction that was not split.
    pub fn is_leaf(&self) -> bool {
        self.children[0] == NONE
    }
}

/// One light's irradiance on one element per unit of its colour.
#[derive(Clone, Copy, Debug)]
pub struct DirectIrradiance {
    /// The light (index into the scene's lights).
    pub light: u32,
    /// Mean irradiance over the element per unit colour.
    pub g: f32,
    /// For a sampled emitter: the element's points disagreed about seeing it (it is in the
    /// emitter's penumbra), so the view gives its pixels more shadow rays from the start.
    pub partly: bool,
}

/// One light's glossy radiance along one interaction per unit of its colour.
#[derive(Clone, Copy, Debug)]
pub struct DirectGlossy {
    /// The light.
    pub light: u32,
    /// Glossy radiance per unit colour.
    pub r: Rgb,
}

/// Direct light per element of a hierarchy, in compressed rows.
#[derive(Clone, Debug, Default)]
pub struct DirectLight {
    /// Per element, the lights that reach it.
    pub irradiance: Vec<DirectIrradiance>,
    /// `irradiance[start[p]..start[p + 1]]` belong to patch `p` (empty but for elements).
    pub start: Vec<u32>,
    /// Per glossy interaction leaf (not toward the eye), what each punctual light reflects
    /// along it.
    pub glossy: Vec<DirectGlossy>,
    /// `glossy[glossy_start[n]..glossy_start[n + 1]]` belong to interaction `n`.
    pub glossy_start: Vec<u32>,
    /// The current colour of each light.
    pub colour: Vec<Rgb>,
    /// Per patch, true for an element that sees part of the sky and not all of it: the view
    /// evaluates the sky again at each of its samples (empty without a sky).
    pub sky_partly: Vec<bool>,
    /// The sampled emitters' polygons: light `punctual + k` is polygon `emitters[k]`.
    pub emitters: Vec<u32>,
    /// Their geometry, as whole polygons.
    pub emitter_geoms: Vec<PatchGeom>,
    /// How many of the lights are the scene's own (punctual lights and the sky).
    pub punctual: u32,
    /// Per input polygon, true for a sampled emitter (empty when there is none).
    pub sampled: Vec<bool>,
}

impl DirectLight {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.irradiance.capacity() * size_of::<DirectIrradiance>()
            + self.glossy.capacity() * size_of::<DirectGlossy>()
            + (self.start.capacity() + self.glossy_start.capacity()) * 4
            + self.colour.capacity() * size_of::<Rgb>()
            + self.sky_partly.capacity()
            + self.emitters.capacity() * 4
            + self.emitter_geoms.capacity() * size_of::<PatchGeom>()
            + self.sampled.capacity()
    }

    /// True when input polygon `input` is a sampled emitter: its emission reaches Lambertian
    /// surfaces from here, not through the links.
    #[inline]
    pub fn is_sampled(&self, input: u32) -> bool {
        self.sampled.get(input as usize).copied().unwrap_or(false)
    }

    /// The lights of element `p` that are sampled emitters, each with its index among
    /// [`DirectLight::emitters`].
    pub fn emitters_of(&self, p: u32) -> impl Iterator<Item = (usize, &DirectIrradiance)> + '_ {
        let first = self.punctual;
        self.of_element(p)
            .iter()
            .filter(move |d| d.light >= first)
            .map(move |d| ((d.light - first) as usize, d))
    }

    /// True when element `p` sees part of the sky and not all of it.
    pub fn sky_partly(&self, p: u32) -> bool {
        self.sky_partly.get(p as usize).copied().unwrap_or(false)
    }

    /// The lights of element `p` (none without lights).
    fn of_element(&self, p: u32) -> &[DirectIrradiance] {
        match self.start.get(p as usize..p as usize + 2) {
            Some(&[s, e]) => &self.irradiance[s as usize..e as usize],
            _ => &[],
        }
    }

    /// Element `p`'s mean irradiance from light `light` per unit of its colour.
    pub fn stored(&self, p: u32, light: u32) -> f32 {
        self.of_element(p).iter().find(|d| d.light == light).map_or(0.0, |d| d.g)
    }

    /// Element `p`'s irradiance under the current colours.
    pub fn irradiance_of(&self, p: u32) -> Rgb {
        self.of_element(p).iter().map(|d| self.colour[d.light as usize] * d.g).sum()
    }

    /// Interaction `n`'s direct glossy radiance under the current colours.
    pub fn glossy_of(&self, n: u32) -> Rgb {
        if self.glossy_start.is_empty() {
            return Rgb::BLACK;
        }
        let (s, e) = (self.glossy_start[n as usize] as usize, self.glossy_start[n as usize + 1] as usize);
        self.glossy[s..e].iter().map(|d| self.colour[d.light as usize] * d.r).sum()
    }
}

/// The rays of one element: what each met, and their summed direct-light corrections.
#[derive(Clone, Copy, Debug)]
pub struct Rays<'a> {
    /// What each ray met (see [`RayLinks::hits`]).
    pub hits: &'a [(u32, u32)],
    /// Their summed corrections by emitter (see [`RayLinks::corrections`]).
    pub corrections: &'a [(u32, Rgb)],
}

/// The kept rays of every ray-linked element.
#[derive(Clone, Debug, Default)]
pub struct RayLinks {
    /// Rays per element.
    pub per_element: u32,
    /// Per patch, the index of its first ray in `hits`, or [`NONE`] for a patch that gathers
    /// through its links.
    pub first: Vec<u32>,
    /// What each ray met: a patch and its glossy interaction toward the element ([`NONE`]), or
    /// `(NONE, NONE)` for a ray that left the scene or met a back face.
    pub hits: Vec<(u32, u32)>,
    /// Per ray-linked element (in the order of `hits`), its rays' summed corrections of the met
    /// elements' direct light to the points met (see [`Hierarchy::direct_correction`]), per
    /// unit of each sampled emitter's emission: `corrections[start[i]..start[i + 1]]`.
    pub corrections: Vec<(u32, Rgb)>,
    /// See `corrections`.
    pub correction_start: Vec<u32>,
}

impl RayLinks {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.first.capacity() * 4
            + self.hits.capacity() * 8
            + self.corrections.capacity() * std::mem::size_of::<(u32, Rgb)>()
            + self.correction_start.capacity() * 4
    }

    /// The summed direct-light corrections of the rays of the element whose first ray is `first`.
    #[inline]
    fn corrections_of(&self, first: u32) -> &[(u32, Rgb)] {
        let i = (first / self.per_element) as usize;
        &self.corrections[self.correction_start[i] as usize..self.correction_start[i + 1] as usize]
    }

    /// The rays of patch `p`, when it gathers by rays.
    #[inline]
    pub fn of(&self, p: u32) -> Option<Rays<'_>> {
        let s = *self.first.get(p as usize)?;
        (s != NONE).then(|| Rays {
            hits: &self.hits[s as usize..(s + self.per_element) as usize],
            corrections: self.corrections_of(s),
        })
    }
}

/// The refined interaction hierarchy and its radiances.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// Patch arena.
    pub patches: Vec<Patch>,
    /// Root patch of each input polygon.
    pub roots: Vec<u32>,
    /// Interaction arena.
    pub nodes: Vec<Node>,
    /// Root interaction of each (reflector input, receiver input or `u32::MAX` for the eye).
    pub node_roots: HashMap<(u32, u32), u32>,
    /// Diffuse links sorted by receiver.
    pub dlinks: Vec<DLink>,
    /// `dlinks[dlink_start[p]..dlink_start[p + 1]]` are the links into patch `p`.
    pub dlink_start: Vec<u32>,
    /// Diffuse links expanded to the elements under their receivers, with the form factor
    /// recomputed from each element: what the gather iterates over (see [`Hierarchy::assemble`]).
    pub leaf_links: Vec<DLink>,
    /// `leaf_links[leaf_start[p]..leaf_start[p + 1]]` are the expanded links into patch `p`.
    pub leaf_start: Vec<u32>,
    /// For each of `leaf_links`, how its source's light reaches the element: the source's
    /// children's shares of the form factor, in 65535ths ([`NO_SHARES`] for a source that is
    /// an element, whose own radiance it takes). See [`Hierarchy::expand_to_leaves`].
    pub leaf_shares: Vec<[u16; 4]>,
    /// The expanded links whose form factor or visibility varies across their element (partly
    /// occluded, or near enough that `F` changes by more than [`DETAIL_SPREAD`](super::DETAIL_SPREAD) across it):
    /// the image re-evaluates these at each pixel; the rest it takes from the element.
    pub detail_links: Vec<DLink>,
    /// `detail_links[detail_start[p]..detail_start[p + 1]]` belong to element `p`.
    pub detail_start: Vec<u32>,
    /// The cluster tree over the input polygons.
    pub clusters: Arc<ClusterTree>,
    /// Links with a cluster at one end or both, receivers that are patches first (sorted by
    /// patch), then receivers that are clusters (sorted by cluster).
    pub clinks: Vec<CLink>,
    /// Near links, ordered as `clinks`.
    pub nlinks: Vec<NLink>,
    /// Triple links from cluster sources, sorted by receiving interaction.
    pub ctlinks: Vec<CTLink>,
    /// `ctlinks[ctlink_start[n]..ctlink_start[n + 1]]` are those into interaction `n`.
    pub ctlink_start: Vec<u32>,
    /// Triple links sorted by receiving interaction.
    pub tlinks: Vec<TLink>,
    /// `tlinks[tlink_start[n]..tlink_start[n + 1]]` are the links into interaction `n`.
    pub tlink_start: Vec<u32>,
    /// Emitted radiance of each input polygon.
    pub emission: Vec<Rgb>,
    /// Lambertian reflectance of each input polygon.
    pub rho_d: Vec<Rgb>,
    /// Per patch, what its polygon's texture averages over it against the polygon's mean
    /// (reflectance, emission): a textured element reflects (or emits) by its own part of the
    /// texture. Empty when no polygon is textured.
    pub tints: Vec<[Rgb; 2]>,
    /// Aeps in scene units, as refined.
    pub aeps_abs: f32,
    /// The radiance weight of each input polygon that refinement used (estimated outgoing
    /// radiance at unit emission; see `solver::radiance_weights`), kept so that the view
    /// chooses its per-pixel work by the same, emission-independent measure.
    pub input_weights: Vec<f32>,
    /// Per patch, `Σ ff · weight(source)` over its expanded links: the scale against which the
    /// view judges whether one link is worth re-evaluating at a pixel.
    pub gather_weight: Vec<f32>,
    /// Direct light of the lights that are not surfaces, per element and glossy interaction.
    pub direct: DirectLight,
    /// Per input polygon, true when cluster or near links reach it (see
    /// [`Hierarchy::clustered_receivers`]).
    pub clustered: Vec<bool>,
    /// The rays the elements of those polygons gather their indirect light by.
    pub ray_links: RayLinks,
}

impl Hierarchy {
    /// Index of patch `key`, creating it, its ancestors and their siblings as needed.
    pub fn ensure_patch(&mut self, key: PatchKey) -> u32 {
        let mut idx = self.roots[key.input as usize];
        for level in 1..=key.depth {
            if self.patches[idx as usize].is_leaf() {
                self.split_patch(idx);
            }
            idx = self.patches[idx as usize].children[key.child_at(level) as usize];
        }
        idx
    }

    pub(super) fn split_patch(&mut self, idx: u32) {
        let geom = self.patches[idx as usize].geom;
        let b = self.patches[idx as usize].b;
        let first = self.patches.len() as u32;
        for (c, g) in geom.children().into_iter().enumerate() {
            self.patches.push(Patch { geom: g, parent: idx, children: [NONE; 4], b, bg: Rgb::BLACK });
            self.patches[idx as usize].children[c] = first + c as u32;
        }
    }

    /// The deepest existing patch that is `key` or contains it.
    pub fn find_patch(&self, key: PatchKey) -> u32 {
        let mut idx = self.roots[key.input as usize];
        for level in 1..=key.depth {
            let p = &self.patches[idx as usize];
            if p.is_leaf() {
                break;
            }
            idx = p.children[key.child_at(level) as usize];
        }
        idx
    }

    /// The radiance table a second refinement pass weighs sources by: each patch's largest
    /// channel and its spread over the patch's elements.
    pub fn prior_radiance(&self) -> PriorRadiance {
        // Children follow their parents in the arena: one pass up gathers each subtree's range.
        let n = self.patches.len();
        let (mut lo, mut hi) = (vec![f32::INFINITY; n], vec![f32::NEG_INFINITY; n]);
        for p in (0..n).rev() {
            let patch = &self.patches[p];
            if patch.is_leaf() {
                let b = patch.b.max_channel();
                lo[p] = lo[p].min(b);
                hi[p] = hi[p].max(b);
            }
            if patch.parent != NONE {
                let q = patch.parent as usize;
                lo[q] = lo[q].min(lo[p]);
                hi[q] = hi[q].max(hi[p]);
            }
        }
        PriorRadiance {
            roots: self.roots.clone(),
            children: self.patches.iter().map(|p| p.children).collect(),
            radiance: self.patches.iter().map(|p| p.b.max_channel()).collect(),
            spread: lo.iter().zip(&hi).map(|(l, h)| if h >= l { h - l } else { 0.0 }).collect(),
        }
    }

    /// Elements: leaf patches.
    pub fn element_count(&self) -> usize {
        self.patches.iter().filter(|p| p.is_leaf()).count()
    }

    /// Bytes held by the hierarchy's arenas.
    pub fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.patches.capacity() * size_of::<Patch>()
            + self.nodes.capacity() * size_of::<Node>()
            + (self.dlinks.capacity() + self.leaf_links.capacity() + self.detail_links.capacity())
                * size_of::<DLink>()
            + (self.leaf_start.capacity() + self.detail_start.capacity()) * 4
            + self.leaf_shares.capacity() * size_of::<[u16; 4]>()
            + (self.input_weights.capacity() + self.gather_weight.capacity()) * 4
            + self.tlinks.capacity() * size_of::<TLink>()
            + self.clinks.capacity() * size_of::<CLink>()
            + self.nlinks.capacity() * size_of::<NLink>()
            + self.ctlinks.capacity() * size_of::<CTLink>()
            + self.ctlink_start.capacity() * 4
            + self.clusters.bytes()
            + (self.dlink_start.capacity() + self.tlink_start.capacity() + self.roots.capacity()) * 4
            + self.node_roots.capacity() * (size_of::<(u32, u32)>() + 4 + 8)
            + (self.emission.capacity() + self.rho_d.capacity()) * size_of::<Rgb>()
            + self.tints.capacity() * size_of::<[Rgb; 2]>()
            + self.direct.bytes()
            + self.clustered.capacity()
            + self.ray_links.bytes()
    }
}

/// Compressed-row starts for sorted row indices.
pub(super) fn row_starts(rows: impl Iterator<Item = u32>, n: usize) -> Vec<u32> {
    let mut counts = vec![0u32; n + 1];
    for r in rows {
        counts[r as usize + 1] += 1;
    }
    for i in 0..n {
        counts[i + 1] += counts[i];
    }
    counts
}
