//! The eye as an object of the hierarchy (section 3): triples through glossy reflectors toward
//! the eye, refined with the view and resolved against a solved hierarchy, which the pixels read.

use std::collections::HashMap;

use glam::Vec3;

use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::scene::{Camera, Scene};
use crate::solver::{End, Hierarchy, Progress, RefineContext, SolveError, SolverParams, Target};

/// The source of an eye link: a patch, or a cluster read along one direction (an entry of
/// [`View::cluster_sources`]).
#[derive(Clone, Copy, Debug)]
pub(super) enum EyeSource {
    Patch(PatchGeom),
    Cluster(u32),
}

/// A triple link toward the eye, resolved against a solved hierarchy.
#[derive(Clone, Debug)]
pub(super) struct EyeLink {
    pub(super) src: EyeSource,
    /// The hierarchy's patch holding the source's radiance, and its glossy interaction toward
    /// the reflector (or NONE).
    pub(super) src_idx: u32,
    pub(super) src_node: u32,
    pub(super) vis: f32,
}

/// The view: eye triples grouped by reflector patch.
#[derive(Clone, Debug)]
pub struct View {
    pub(super) camera: Camera,
    pub(super) links: Vec<EyeLink>,
    pub(super) by_patch: HashMap<PatchKey, (u32, u32)>,
    /// Every patch of the eye refinement and its ancestors (for the per-pixel walk).
    pub(super) eye_patches: HashMap<PatchKey, ()>,
    /// The clusters eye links read, each with the direction toward its reflector.
    pub(super) cluster_sources: Vec<(u32, Vec3)>,
    /// Number of triples toward the eye.
    pub triples: usize,
}

impl View {
    /// Refine the eye triples of `camera` and resolve their source radiance in `h`.
    pub fn build(
        scene: &Scene,
        tracer: &Tracer,
        h: &Hierarchy,
        camera: &Camera,
        params: &SolverParams,
        progress: &dyn Progress,
    ) -> Result<View, SolveError> {
        let ctx = RefineContext::new(scene, &h.clusters, tracer, params).with_progress(progress);
        let mut raw = ctx.refine_eye(camera.position, progress)?;
        raw.sort_by_key(|l| l.j);
        let mut links = Vec::with_capacity(raw.len());
        let mut by_patch: HashMap<PatchKey, (u32, u32)> = HashMap::new();
        let mut eye_patches = HashMap::new();
        let mut cluster_sources = Vec::new();
        for t in &raw {
            let j_idx = h.find_patch(t.j);
            let start = links.len() as u32;
            let link = match t.src {
                End::Patch(key) => {
                    let src_idx = h.find_patch(key);
                    let node = h.find_node(src_idx, Target::Patch(j_idx));
                    EyeLink {
                        src: EyeSource::Patch(PatchGeom::of_key(key, &scene.polygons[key.input as usize])),
                        src_idx,
                        src_node: node.unwrap_or(u32::MAX),
                        vis: t.vis,
                    }
                }
                End::Cluster(c) => {
                    cluster_sources.push((c, t.dir));
                    EyeLink {
                        src: EyeSource::Cluster((cluster_sources.len() - 1) as u32),
                        src_idx: c,
                        src_node: u32::MAX,
                        vis: t.vis,
                    }
                }
            };
            links.push(link);
            let e = by_patch.entry(t.j).or_insert((start, start));
            e.1 = start + 1;
            let mut k = t.j;
            loop {
                eye_patches.insert(k, ());
                match k.parent() {
                    Some(p) => k = p,
                    None => break,
                }
            }
        }
        Ok(View {
            camera: camera.clone(),
            triples: links.len(),
            links,
            by_patch,
            eye_patches,
            cluster_sources,
        })
    }

    /// Patches and elements of the hierarchy and the eye refinement together (a split makes
    /// four children, so the siblings of every eye-refined patch count).
    pub fn patch_counts(&self, h: &Hierarchy) -> (usize, usize) {
        let mut keys: std::collections::HashSet<PatchKey> = h.patches.iter().map(|p| p.geom.key).collect();
        for k in self.eye_patches.keys() {
            if let Some(parent) = k.parent() {
                for c in 0..4 {
                    keys.insert(parent.child(c));
                }
            }
        }
        let elements = keys
            .iter()
            .filter(|k| k.depth >= crate::geometry::patch::MAX_DEPTH || !keys.contains(&k.child(0)))
            .count();
        (keys.len(), elements)
    }

    /// Bytes held by the view.
    pub fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.links.capacity() * size_of::<EyeLink>()
            + self.by_patch.capacity() * (size_of::<PatchKey>() + 8 + 8)
            + self.eye_patches.capacity() * (size_of::<PatchKey>() + 8)
            + self.cluster_sources.capacity() * size_of::<(u32, Vec3)>()
    }
}
