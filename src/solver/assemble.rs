//! Assembly: the hierarchy's arenas built from refinement's output. Every patch a link names is
//! made with its ancestors, every interaction a triple lands on with its tree, each link in
//! index form beside the interaction its glossy source sends it through; then the links are
//! sorted into rows, expanded to elements, and the direct light and ray links computed, within
//! the job's limits.

use std::collections::HashMap;
use std::sync::Arc;

use super::hierarchy::{
    row_starts, CLink, CTLink, DLink, Hierarchy, Member, NLink, Patch, TLink, Target, NONE,
};
use super::links::{End, Refined};
use super::params::SolverParams;
use super::SolveError;
use crate::geometry::cluster::ClusterTree;
use crate::geometry::patch::polygon_uv;
use crate::geometry::{PatchGeom, Tracer};
use crate::rgb::Rgb;
use crate::scene::texture::stratified;
use crate::scene::Scene;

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
        h.clustered = h.clustered_receivers(super::refine::RefineContext::ray_linked(scene, params));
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
