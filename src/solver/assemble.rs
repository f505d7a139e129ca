//! The refined hierarchy as flat arenas: patches (one quadtree per input polygon), glossy
//! interactions (one tree per reflector/receiver input pair), and the links between them in
//! compressed rows by receiver, ready for gathering.

use std::collections::HashMap;
use std::sync::Arc;

use glam::Vec3;

use super::estimate::{canonical_split, Side};
use super::links::{End, PriorRadiance, Refined, NORMAL_BINS};
use super::{SolveError, SolverParams};
use crate::geometry::cluster::ClusterTree;
use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::rgb::Rgb;
use crate::scene::Scene;

/// "No index" in the arenas.
pub const NONE: u32 = u32::MAX;

/// Rays that re-check, per element, a link its coarser pair judged fully visible.
const VISIBILITY_PROBE_RAYS: u32 = 8;

/// The re-check runs when `visibility_rays` is at least this (`normal` and `high`).
const PROBE_FROM_RAYS: u32 = 32;

/// Relative spread of a form factor across an element above which the image re-evaluates the
/// link at every pixel rather than take the element's value. At 0.1 the lamp's light on the
/// Cornell box's back wall showed its elements (`high` 3.0% against 2.7% at 0.03, for 10% more
/// image time; 0.01 buys nothing more: README, Accuracy).
pub const DETAIL_SPREAD: f32 = 0.03;

/// Points an element's exposed part is found from (`estimate::exposed_points`).
const EXPOSURE_POINTS: u32 = 36;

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

/// The receiving end of a glossy interaction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    /// A patch (index into the patch arena).
    Patch(u32),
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
    /// Children (all [`NONE`] for a leaf), made by splitting `split`.
    pub children: [u32; 4],
    /// Which end the children split.
    pub split: Side,
    /// Glossy radiance `L` toward `to`.
    pub l: Rgb,
    /// Radiance gathered in the current iteration.
    pub lg: Rgb,
}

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
    /// The expanded links whose form factor or visibility varies across their element (partly
    /// occluded, or near enough that `F` changes by more than [`DETAIL_SPREAD`] across it):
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
    /// Triple links sorted by receiving interaction.
    pub tlinks: Vec<TLink>,
    /// `tlinks[tlink_start[n]..tlink_start[n + 1]]` are the links into interaction `n`.
    pub tlink_start: Vec<u32>,
    /// Emitted radiance of each input polygon.
    pub emission: Vec<Rgb>,
    /// Lambertian reflectance of each input polygon.
    pub rho_d: Vec<Rgb>,
    /// Aeps in scene units, as refined.
    pub aeps_abs: f32,
    /// The radiance weight of each input polygon that refinement used (estimated outgoing
    /// radiance; see `solver::radiance_weights`), kept so that the view chooses its
    /// per-pixel work by the same, emission-independent measure.
    pub input_weights: Vec<f32>,
    /// Per patch, `Σ ff · weight(source)` over its expanded links: the scale against which the
    /// view judges whether one link is worth re-evaluating at a pixel.
    pub gather_weight: Vec<f32>,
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
            detail_links: Vec::new(),
            detail_start: Vec::new(),
            clusters,
            clinks: Vec::new(),
            nlinks: Vec::new(),
            tlinks: Vec::new(),
            tlink_start: Vec::new(),
            emission: scene.polygons.iter().map(|p| p.emission).collect(),
            rho_d: scene.polygons.iter().map(|p| scene.material_of(p).diffuse).collect(),
            aeps_abs,
            input_weights: super::weights::radiance_weights(scene).radiance,
            gather_weight: Vec::new(),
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
        let mut tl: Vec<TLink> = Vec::with_capacity(triples.len());
        for t in triples {
            let j = h.ensure_patch(t.j);
            let to = match t.k {
                Some(k) => Target::Patch(h.ensure_patch(k)),
                None => Target::Eye,
            };
            let dst = h.ensure_node(j, to);
            let src = h.ensure_patch(t.src);
            tl.push(TLink { src, src_node: NONE, dst, r: t.r, alpha: t.alpha, vis: t.vis });
        }
        for (link, t) in tl.iter_mut().zip(triples) {
            let j = h.find_patch(t.j);
            link.src_node = h.find_node(link.src, Target::Patch(j)).unwrap_or(NONE);
        }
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
        let mut cl: Vec<CLink> = Vec::with_capacity(refined.cluster.len());
        for c in &refined.cluster {
            let (src, dst) = (member(&mut h, c.src), member(&mut h, c.dst));
            cl.push(CLink { src, dst, dir: c.dir, g: c.g });
        }
        cl.sort_by_key(|l| receiver_order(&l.dst));
        h.clinks = cl;
        let mut nl: Vec<NLink> = Vec::with_capacity(refined.near.len());
        for c in &refined.near {
            let (src, dst) = (member(&mut h, c.src), member(&mut h, c.dst));
            nl.push(NLink { src, dst, dir: c.dir, g: c.g, f: c.f });
        }
        nl.sort_by_key(|l| receiver_order(&l.dst));
        h.nlinks = nl;
        dl.sort_by_key(|l| l.dst);
        tl.sort_by_key(|l| l.dst);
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
        // The expanded links, and at most as many detail links, come on top of what is there.
        let expanded_bytes = 2 * expanded.saturating_mul(std::mem::size_of::<DLink>());
        if h.bytes().saturating_add(expanded_bytes) > params.max_memory_mb.saturating_mul(1_000_000) {
            return Err(SolveError::Limit { what: "MB of link memory", limit: params.max_memory_mb });
        }
        if h.element_count() > params.max_elements {
            return Err(SolveError::Limit { what: "elements", limit: params.max_elements });
        }
        h.expand_to_leaves(tracer, params);
        Ok(h)
    }

    /// How many links [`Hierarchy::expand_to_leaves`] would make: for every element, the
    /// links into it and its ancestors.
    fn expanded_link_count(&self) -> usize {
        let mut chain = vec![0usize; self.patches.len()];
        let mut total = 0usize;
        // Parents precede their children in the arena, so one pass down accumulates chains.
        for p in 0..self.patches.len() {
            let own = (self.dlink_start[p + 1] - self.dlink_start[p]) as usize;
            let parent = self.patches[p].parent;
            chain[p] = own + if parent == NONE { 0 } else { chain[parent as usize] };
            if self.patches[p].is_leaf() {
                total = total.saturating_add(chain[p]);
            }
        }
        total
    }

    /// The pieces of glossy patch `src` whose radiance toward element `e` the interaction tree
    /// tells apart, each with its interaction: `src` itself unless the tree splits it below
    /// (`src`, `e`), then its children, recursively. A coarse link from a glossy source reads
    /// the radiance toward its own element this way, not an average over the source (or over a
    /// coarser receiver) that dilutes a sharp reflection (a slab mirroring the lamp onto the
    /// floor at its foot lost nine tenths of it).
    fn glossy_pieces(&self, src: u32, e: u32, out: &mut Vec<(u32, u32)>) {
        let Some(n) = self.find_node(src, Target::Patch(e)) else {
            out.push((src, NONE));
            return;
        };
        let node = &self.nodes[n as usize];
        if node.from == src && node.split == Side::From && node.children[0] != NONE {
            for c in self.patches[src as usize].children {
                self.glossy_pieces(c, e, out);
            }
        } else {
            out.push((src, n));
        }
    }

    /// Expand every diffuse link to the elements under its receiver, recomputing `F` from each
    /// element. Pushing a coarse link's gathered radiance down unchanged (section 3.4) gives
    /// every element the receiver's *average* form factor; near a corner or a contact the
    /// elements' true form factors differ from that average, and the sum over an element's
    /// links then misses what it really sees (a closed box came out wrong in its corners).
    /// Evaluated per element, the sources of the links along an element's ancestor chain
    /// partition what it sees, so the sum is right however coarse the links: refinement still
    /// chooses the sources, the elements receive.
    ///
    /// A partly visible link gets its visible fraction re-estimated from each element, so
    /// shadows are resolved to the elements without noise in the image.
    fn expand_to_leaves(&mut self, tracer: &Tracer, params: &SolverParams) {
        use rayon::prelude::*;
        let leaves: Vec<u32> =
            (0..self.patches.len() as u32).filter(|&p| self.patches[p as usize].is_leaf()).collect();
        let per_leaf: Vec<(Vec<DLink>, Vec<DLink>)> = leaves
            .par_iter()
            .map(|&e| {
                let eg = &self.patches[e as usize].geom;
                let mut out = Vec::new();
                let mut detail = Vec::new();
                let mut pieces = Vec::new();
                // The element's exposed points, found when a partial visibility first needs them
                // (`None` while not, or when the whole element is exposed).
                let mut exposed: Option<Option<Vec<glam::Vec3>>> = None;
                let mut q = e;
                loop {
                    let (s, t) =
                        (self.dlink_start[q as usize] as usize, self.dlink_start[q as usize + 1] as usize);
                    for l in &self.dlinks[s..t] {
                        pieces.clear();
                        if l.src_node == NONE {
                            pieces.push((l.src, NONE));
                        } else {
                            self.glossy_pieces(l.src, e, &mut pieces);
                        }
                        for &(piece, node) in &pieces {
                            let src = &self.patches[piece as usize].geom;
                            let (f, spread) = super::estimate::patch_form_factor(eg, src);
                            let estimate = || {
                                super::estimate::visibility(
                                    tracer,
                                    eg,
                                    src,
                                    params.visibility_rays,
                                    params.seed,
                                )
                            };
                            let vis = if l.vis < 1.0 && (q != e || piece != l.src) {
                                estimate()
                            } else if l.vis >= 1.0 && params.visibility_rays >= PROBE_FROM_RAYS {
                                // "Fully visible" may be a coarser pair's verdict, inherited
                                // (section 4.3), and miss an occluder only this element sees (the
                                // floor at a box's foot): a few probe rays check it, a full
                                // estimate if they hit. It darkened whatever stood on a floor
                                // while an element's visibility counted its part under the box
                                // as shadow (README, Accuracy); from the exposed part, it does
                                // not, and `normal` probes too.
                                let probe = super::estimate::visibility(
                                    tracer,
                                    eg,
                                    src,
                                    VISIBILITY_PROBE_RAYS,
                                    params.seed ^ 0x9E0B,
                                );
                                if probe >= 1.0 {
                                    1.0
                                } else {
                                    estimate()
                                }
                            } else {
                                l.vis
                            };
                            // That visibility is the whole element's. Where back faces enclose
                            // part of it, what is seen of the element is its exposed part, which
                            // gathers all of it: its visibility is taken from there.
                            let seen = if vis < 1.0 {
                                let points = exposed.get_or_insert_with(|| {
                                    super::estimate::exposed_points(tracer, eg, EXPOSURE_POINTS, params.seed)
                                });
                                match points {
                                    Some(points) => super::estimate::visibility_from_points(
                                        tracer,
                                        eg,
                                        points,
                                        src,
                                        params.visibility_rays,
                                        params.seed,
                                    ),
                                    None => vis,
                                }
                            } else {
                                vis
                            };
                            let ff = f * seen;
                            if ff > 0.0 {
                                let link = DLink { src: piece, src_node: node, dst: e, ff, vis: seen };
                                out.push(link);
                                // A partial visibility found here (by a probe) varies across
                                // the element as much as one inherited: the pixels resolve it.
                                if vis < 1.0 || spread > DETAIL_SPREAD * f {
                                    detail.push(link);
                                }
                            }
                        }
                    }
                    q = self.patches[q as usize].parent;
                    if q == NONE {
                        break;
                    }
                }
                (out, detail)
            })
            .collect();
        let (links, detail): (Vec<Vec<DLink>>, Vec<Vec<DLink>>) = per_leaf.into_iter().unzip();
        // Leaves were visited in index order, so the rows come out sorted by element.
        self.leaf_links = links.into_iter().flatten().collect();
        let mut gw = vec![0.0f32; self.patches.len()];
        for l in &self.leaf_links {
            gw[l.dst as usize] +=
                l.ff * self.input_weights[self.patches[l.src as usize].geom.key.input as usize];
        }
        self.gather_weight = gw;
        self.detail_links = detail.into_iter().flatten().collect();
        self.leaf_start = row_starts(self.leaf_links.iter().map(|l| l.dst), self.patches.len());
        self.detail_start = row_starts(self.detail_links.iter().map(|l| l.dst), self.patches.len());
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

    fn split_patch(&mut self, idx: u32) {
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

    fn target_input(&self, to: Target) -> u32 {
        match to {
            Target::Patch(p) => self.patches[p as usize].geom.key.input,
            Target::Eye => u32::MAX,
        }
    }

    fn target_geom(&self, to: Target) -> Option<&PatchGeom> {
        match to {
            Target::Patch(p) => Some(&self.patches[p as usize].geom),
            Target::Eye => None,
        }
    }

    /// Index of interaction `(from, to)`, created with its ancestors by descending from the
    /// root along the canonical splits. Should the canonical path not reach it, the deepest
    /// interaction that contains it.
    pub fn ensure_node(&mut self, from: u32, to: Target) -> u32 {
        let from_key = self.patches[from as usize].geom.key;
        let root_key = (from_key.input, self.target_input(to));
        let mut n = match self.node_roots.get(&root_key) {
            Some(&n) => n,
            None => {
                let root_from = self.roots[from_key.input as usize];
                let root_to = match to {
                    Target::Patch(_) => Target::Patch(self.roots[root_key.1 as usize]),
                    Target::Eye => Target::Eye,
                };
                let idx = self.new_node(root_from, root_to, NONE);
                self.node_roots.insert(root_key, idx);
                idx
            }
        };
        loop {
            let node = &self.nodes[n as usize];
            if node.from == from && node.to == to {
                return n;
            }
            let Some(c) = self.descend_index(n, from, to) else {
                return n;
            };
            if self.nodes[n as usize].children[0] == NONE {
                self.split_node(n);
            }
            n = self.nodes[n as usize].children[c];
        }
    }

    /// The deepest existing interaction containing `(from, to)`, if its tree exists.
    pub fn find_node(&self, from: u32, to: Target) -> Option<u32> {
        let from_key = self.patches[from as usize].geom.key;
        let mut n = *self.node_roots.get(&(from_key.input, self.target_input(to)))?;
        loop {
            let node = &self.nodes[n as usize];
            if (node.from == from && node.to == to) || node.children[0] == NONE {
                return Some(n);
            }
            match self.descend_index(n, from, to) {
                Some(c) => n = node.children[c],
                None => return Some(n),
            }
        }
    }

    /// Which child of interaction `n` leads toward `(from, to)`, when one does.
    fn descend_index(&self, n: u32, from: u32, to: Target) -> Option<usize> {
        let node = &self.nodes[n as usize];
        let side = if node.children[0] == NONE {
            let fg = &self.patches[node.from as usize].geom;
            canonical_split(fg, self.target_geom(node.to), self.aeps_abs)
        } else {
            node.split
        };
        let fk = self.patches[node.from as usize].geom.key;
        let want_from = self.patches[from as usize].geom.key;
        match side {
            Side::From if fk.depth < want_from.depth && fk.contains(want_from) => {
                Some(want_from.child_at(fk.depth + 1) as usize)
            }
            Side::To => {
                let (Target::Patch(t), Target::Patch(want)) = (node.to, to) else { return None };
                let tk = self.patches[t as usize].geom.key;
                let want_to = self.patches[want as usize].geom.key;
                (tk.depth < want_to.depth && tk.contains(want_to))
                    .then(|| want_to.child_at(tk.depth + 1) as usize)
            }
            _ => None,
        }
    }

    fn new_node(&mut self, from: u32, to: Target, parent: u32) -> u32 {
        self.nodes.push(Node {
            from,
            to,
            parent,
            children: [NONE; 4],
            split: Side::None,
            l: Rgb::BLACK,
            lg: Rgb::BLACK,
        });
        (self.nodes.len() - 1) as u32
    }

    fn split_node(&mut self, n: u32) {
        let (from, to) = (self.nodes[n as usize].from, self.nodes[n as usize].to);
        let side = canonical_split(&self.patches[from as usize].geom, self.target_geom(to), self.aeps_abs);
        let mut kids = [NONE; 4];
        match side {
            Side::From => {
                if self.patches[from as usize].is_leaf() {
                    self.split_patch(from);
                }
                let pc = self.patches[from as usize].children;
                for c in 0..4 {
                    kids[c] = self.new_node(pc[c], to, n);
                }
            }
            Side::To => {
                let Target::Patch(t) = to else { return };
                if self.patches[t as usize].is_leaf() {
                    self.split_patch(t);
                }
                let pc = self.patches[t as usize].children;
                for c in 0..4 {
                    kids[c] = self.new_node(from, Target::Patch(pc[c]), n);
                }
            }
            Side::None => return,
        }
        let node = &mut self.nodes[n as usize];
        node.children = kids;
        node.split = side;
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
            + (self.input_weights.capacity() + self.gather_weight.capacity()) * 4
            + self.tlinks.capacity() * size_of::<TLink>()
            + self.clinks.capacity() * size_of::<CLink>()
            + self.nlinks.capacity() * size_of::<NLink>()
            + self.clusters.bytes()
            + (self.dlink_start.capacity() + self.tlink_start.capacity() + self.roots.capacity()) * 4
            + self.node_roots.capacity() * (size_of::<(u32, u32)>() + 4 + 8)
            + (self.emission.capacity() + self.rho_d.capacity()) * size_of::<Rgb>()
    }
}

/// Compressed-row starts for sorted row indices.
fn row_starts(rows: impl Iterator<Item = u32>, n: usize) -> Vec<u32> {
    let mut counts = vec![0u32; n + 1];
    for r in rows {
        counts[r as usize + 1] += 1;
    }
    for i in 0..n {
        counts[i + 1] += counts[i];
    }
    counts
}
