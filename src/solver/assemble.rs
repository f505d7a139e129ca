//! The refined hierarchy as flat arenas: patches (one quadtree per input polygon), glossy
//! interactions (one tree per reflector/receiver input pair), and the links between them in
//! compressed rows by receiver, ready for gathering.

use std::collections::HashMap;
use std::sync::Arc;

use glam::Vec3;

use super::interactions::{Node, Target};
use super::links::{End, PriorRadiance, Refined, NORMAL_BINS};
use super::{SolveError, SolverParams};
use crate::geometry::cluster::ClusterTree;
use crate::geometry::patch::polygon_uv;
use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::rgb::Rgb;
use crate::scene::texture::stratified;
use crate::scene::Scene;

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
    pub direct: super::direct::DirectLight,
    /// Per input polygon, true when cluster or near links reach it (see
    /// [`Hierarchy::clustered_receivers`]).
    pub clustered: Vec<bool>,
    /// The rays the elements of those polygons gather their indirect light by.
    pub ray_links: super::ray_links::RayLinks,
}

impl Hierarchy {
    /// Assemble the arenas from the refinement's links.
    pub fn assemble(
        scene: &Scene,
        clusters: Arc<ClusterTree>,
        tracer: &Tracer,
        params: &SolverParams,
        aeps_abs: f32,
        refined: &Refined,
    ) -> Result<Hierarchy, SolveError> {
        let (diffuse, triples) = (&refined.diffuse, &refined.triples);
        let mut h = Hierarchy {
            patches: Vec::new(),
            roots: Vec::new(),
            nodes: Vec::new(),
            node_roots: HashMap::new(),
            dlinks: Vec::new(),
            dlink_start: Vec::new(),
            leaf_links: Vec::new(),
            leaf_start: Vec::new(),
            leaf_shares: Vec::new(),
            detail_links: Vec::new(),
            detail_start: Vec::new(),
            clusters,
            clinks: Vec::new(),
            nlinks: Vec::new(),
            ctlinks: Vec::new(),
            ctlink_start: Vec::new(),
            tlinks: Vec::new(),
            tlink_start: Vec::new(),
            emission: scene.polygons.iter().map(|p| p.emission).collect(),
            rho_d: scene.polygons.iter().map(|p| scene.diffuse_of(p)).collect(),
            tints: Vec::new(),
            aeps_abs,
            // The weights refinement used, at unit emission: a re-light chooses the same
            // per-pixel work as a fresh solve with its light.
            input_weights: refined.weights.clone(),
            gather_weight: Vec::new(),
            direct: Default::default(),
            clustered: Vec::new(),
            ray_links: Default::default(),
        };
        for (i, p) in scene.polygons.iter().enumerate() {
            h.roots.push(h.patches.len() as u32);
            h.patches.push(Patch {
                geom: PatchGeom::root(i as u32, p),
                parent: NONE,
                children: [NONE; 4],
                b: p.emission,
                bg: Rgb::BLACK,
            });
        }
        // Receivers of triples first: they define the interaction trees.
        // Each link's reflector beside it, for the source node found once all nodes exist.
        let count = triples.iter().map(Vec::len).sum();
        let (mut tl, mut tl_j): (Vec<TLink>, Vec<u32>) =
            (Vec::with_capacity(count), Vec::with_capacity(count));
        let mut ctl: Vec<CTLink> = Vec::new();
        for t in triples.iter().flatten() {
            let j = h.ensure_patch(t.j);
            let to = match t.k {
                Some(End::Patch(k)) => Target::Patch(h.ensure_patch(k)),
                Some(End::Cluster(c)) => Target::Cluster(c),
                None => Target::Eye,
            };
            let dst = h.ensure_node(j, to);
            match t.src {
                End::Patch(key) => {
                    let src = h.ensure_patch(key);
                    tl.push(TLink { src, src_node: NONE, dst, r: t.r, alpha: t.alpha, vis: t.vis });
                    tl_j.push(j);
                }
                End::Cluster(c) => ctl.push(CTLink { src: c, dir: t.dir, dst, r: t.r }),
            }
        }
        for (link, &j) in tl.iter_mut().zip(&tl_j) {
            link.src_node = h.find_node(link.src, Target::Patch(j)).unwrap_or(NONE);
        }
        drop(tl_j);
        let mut dl: Vec<DLink> = Vec::with_capacity(diffuse.len());
        for d in diffuse {
            let dst = h.ensure_patch(d.dst);
            let src = h.ensure_patch(d.src);
            dl.push(DLink { src, src_node: NONE, dst, ff: d.ff, vis: d.vis });
        }
        for link in &mut dl {
            link.src_node = h.find_node(link.src, Target::Patch(link.dst)).unwrap_or(NONE);
        }
        let member = |h: &mut Hierarchy, e: End| match e {
            End::Cluster(c) => Member::Cluster(c),
            End::Patch(key) => Member::Patch(h.ensure_patch(key)),
        };
        let receiver_order = |m: &Member| match *m {
            Member::Patch(p) => (0, p),
            Member::Cluster(c) => (1, c),
        };
        // A glossy patch sends toward a receiver what its interaction toward it holds too.
        let source_node = |h: &Hierarchy, src: Member, dst: Member| match (src, dst) {
            (Member::Patch(s), Member::Patch(d)) => h.find_node(s, Target::Patch(d)).unwrap_or(NONE),
            (Member::Patch(s), Member::Cluster(c)) => h.find_node(s, Target::Cluster(c)).unwrap_or(NONE),
            (Member::Cluster(_), _) => NONE,
        };
        let mut cl: Vec<CLink> = Vec::with_capacity(refined.cluster.len());
        for c in &refined.cluster {
            let (src, dst) = (member(&mut h, c.src), member(&mut h, c.dst));
            let src_node = source_node(&h, src, dst);
            cl.push(CLink { src, src_node, dst, dir: c.dir, g: c.g });
        }
        cl.sort_by_key(|l| receiver_order(&l.dst));
        h.clinks = cl;
        let mut nl: Vec<NLink> = Vec::with_capacity(refined.near.len());
        for c in &refined.near {
            let (src, dst) = (member(&mut h, c.src), member(&mut h, c.dst));
            let src_node = source_node(&h, src, dst);
            nl.push(NLink { src, src_node, dst, dir: c.dir, g: c.g, f: c.f });
        }
        nl.sort_by_key(|l| receiver_order(&l.dst));
        h.nlinks = nl;
        h.clustered = h.clustered_receivers(super::RefineContext::ray_linked(scene, params));
        for &key in &refined.sky {
            h.ensure_patch(key);
        }
        dl.sort_by_key(|l| l.dst);
        tl.sort_by_key(|l| l.dst);
        ctl.sort_by_key(|l| l.dst);
        h.ctlink_start = row_starts(ctl.iter().map(|l| l.dst), h.nodes.len());
        h.ctlinks = ctl;
        h.dlink_start = row_starts(dl.iter().map(|l| l.dst), h.patches.len());
        h.tlink_start = row_starts(tl.iter().map(|l| l.dst), h.nodes.len());
        h.dlinks = dl;
        h.tlinks = tl;
        // The expansion to elements multiplies the links by the depth of the trees under their
        // receivers: count it before allocating it, and stop at the same limit as refinement.
        let expanded = h.expanded_link_count();
        if expanded > params.max_triples {
            return Err(SolveError::Limit { what: "element links", limit: params.max_triples });
        }
        // The expanded links, and at most as many detail links, come on top of what is there,
        // and so do the gather's buffers.
        let expanded_bytes = 2 * expanded.saturating_mul(std::mem::size_of::<DLink>());
        let total = h.bytes().saturating_add(expanded_bytes).saturating_add(h.gather_bytes());
        if total > params.max_memory_mb.saturating_mul(1_000_000) {
            return Err(SolveError::Limit { what: "MB of link memory", limit: params.max_memory_mb });
        }
        super::check_process_memory()?;
        if h.element_count() > params.max_elements {
            return Err(SolveError::Limit { what: "elements", limit: params.max_elements });
        }
        h.expand_to_leaves(tracer, params);
        h.tints = patch_tints(scene, &h.patches);
        h.compute_direct(scene, tracer, params.seed);
        h.compute_ray_links(scene, tracer, params.ray_links, params.seed);
        h.reset_radiance();
        // What a sampled emitter gives an element directly counts in its scale too, at the
        // emitter's unit weight (its emission at unit radiance), as its links would have.
        for p in 0..h.patches.len() as u32 {
            let direct: f32 = h.direct.emitters_of(p).map(|(_, d)| d.g * std::f32::consts::FRAC_1_PI).sum();
            h.gather_weight[p as usize] += direct;
        }
        super::check_process_memory()?;
        Ok(h)
    }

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

    /// Bytes one gather allocates for its own buffers: gathered radiance per patch and per
    /// interaction, flux and near-link irradiance per cluster, irradiance per input polygon.
    pub fn gather_bytes(&self) -> usize {
        use std::mem::size_of;
        let per_cluster = size_of::<super::gather_cluster::BinnedFlux>() + NORMAL_BINS * size_of::<Rgb>() + 4;
        (self.patches.len() * 2 + self.nodes.len()) * size_of::<Rgb>()
            + self.clusters.nodes.len() * per_cluster
            + self.roots.len() * size_of::<Rgb>()
            + (self.clinks.len() + self.nlinks.len()) * (size_of::<Rgb>() + size_of::<(Rgb, Vec3)>())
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

/// [`Hierarchy::tints`]: each patch's part of its polygon's texture, from a stratified grid over
/// the patch; empty when no polygon has a texture transport reads.
fn patch_tints(scene: &Scene, patches: &[Patch]) -> Vec<[Rgb; 2]> {
    use rayon::prelude::*;
    const SIDE: u32 = 6;
    if !scene.polygons.iter().any(|p| scene.transport_texture(p).is_some()) {
        return Vec::new();
    }
    patches
        .par_iter()
        .with_min_len(1024)
        .map(|patch| {
            if patch.parent == NONE {
                return [Rgb::splat(1.0); 2];
            }
            let poly = &scene.polygons[patch.geom.key.input as usize];
            // Lazy: the points are mapped only for a textured polygon.
            let params = stratified(SIDE, patch.geom.triangle).map(|s| polygon_uv(poly, patch.geom.point(s)));
            scene.part_tint(poly, params).map_or([Rgb::splat(1.0); 2], |(r, e)| [r, e])
        })
        .collect()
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
