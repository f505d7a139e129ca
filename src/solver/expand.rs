//! The diffuse links expanded to the elements under their receivers (see
//! [`Hierarchy::expand_to_leaves`]), and the detail links the image re-evaluates per pixel.

use super::estimate::Side;
use super::hierarchy::{row_starts, DLink, Hierarchy, Target, NONE, NO_SHARES};
use super::params::SolverParams;
use crate::geometry::Tracer;

/// Rays that re-check, per element, a link its coarser pair judged fully visible.
const VISIBILITY_PROBE_RAYS: u32 = 8;

/// The re-check runs when `visibility_rays` is at least this (`normal` and `high`).
const PROBE_FROM_RAYS: u32 = 32;

/// Relative spread of a form factor across an element above which the image re-evaluates the
/// link at every pixel rather than take the element's value: coarser lets a lamp's light show
/// the elements it was solved on, finer costs image time and buys nothing visible.
pub const DETAIL_SPREAD: f32 = 0.03;

/// One element's expanded links, their children's shares, and its detail links.
type ElementLinks = (Vec<DLink>, Vec<[u16; 4]>, Vec<DLink>);

impl Hierarchy {
    /// How many links [`Hierarchy::expand_to_leaves`] would make: for every element, the
    /// links into it and its ancestors.
    pub(super) fn expanded_link_count(&self) -> usize {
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
    ///
    /// A link from a coarse source carries, to each element, its children's radiance weighed
    /// by their form factors from that element ([`Hierarchy::leaf_shares`]), not the source's
    /// area average: the near part of a large source counts most, and where the light varies
    /// over the source (brighter toward a lamp, dimmer down a corridor) the average sent too
    /// much to the dim receivers and too little to the bright ones. In a closed white room
    /// (ρ = 0.9) the light lost that way was 0.3% a bounce, 3-4% of the image (README,
    /// Accuracy).
    pub(super) fn expand_to_leaves(&mut self, tracer: &Tracer, params: &SolverParams) {
        use rayon::prelude::*;
        let leaves: Vec<u32> =
            (0..self.patches.len() as u32).filter(|&p| self.patches[p as usize].is_leaf()).collect();
        let per_leaf: Vec<ElementLinks> = leaves
            .par_iter()
            .map(|&e| {
                let eg = &self.patches[e as usize].geom;
                let mut out = Vec::new();
                let mut shares = Vec::new();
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
                                    super::estimate::exposed_points(
                                        tracer,
                                        eg,
                                        super::estimate::EXPOSURE_POINTS,
                                        params.seed,
                                    )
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
                                shares.push(self.child_shares(eg, piece));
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
                (out, shares, detail)
            })
            .collect();
        let mut links = Vec::with_capacity(per_leaf.len());
        let mut shares = Vec::with_capacity(per_leaf.len());
        let mut detail = Vec::with_capacity(per_leaf.len());
        for (l, s, d) in per_leaf {
            links.push(l);
            shares.push(s);
            detail.push(d);
        }
        // Leaves were visited in index order, so the rows come out sorted by element.
        self.leaf_links = super::concat(links);
        self.leaf_shares = super::concat(shares);
        let mut gw = vec![0.0f32; self.patches.len()];
        for l in &self.leaf_links {
            gw[l.dst as usize] +=
                l.ff * self.input_weights[self.patches[l.src as usize].geom.key.input as usize];
        }
        self.gather_weight = gw;
        self.detail_links = super::concat(detail);
        self.leaf_start = row_starts(self.leaf_links.iter().map(|l| l.dst), self.patches.len());
        self.detail_start = row_starts(self.detail_links.iter().map(|l| l.dst), self.patches.len());
    }

    /// The shares of source `src`'s children in its form factor from element `eg`, in
    /// 65535ths; [`NO_SHARES`] when `src` is an element or its children are not seen.
    fn child_shares(&self, eg: &crate::geometry::PatchGeom, src: u32) -> [u16; 4] {
        let patch = &self.patches[src as usize];
        if patch.is_leaf() {
            return NO_SHARES;
        }
        // From the element's centre: the shares only apportion a form factor already
        // integrated over the element.
        let f = patch.children.map(|c| {
            let g = &self.patches[c as usize].geom;
            crate::geometry::form_factor::form_factor_point_polygon(
                eg.center,
                eg.normal,
                g.vertices(),
                g.normal,
            )
            .max(0.0)
        });
        let sum: f32 = f.iter().sum();
        if !(sum > 0.0 && sum.is_finite()) {
            return NO_SHARES;
        }
        f.map(|x| (x / sum * f32::from(u16::MAX)).round() as u16)
    }
}
