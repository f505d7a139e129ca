//! The scene registry: every registered scene by id, with what renders and the routes read
//! of it (its tracer, content hash, light names and description).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::hash::{DefaultHasher, Hash, Hasher};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use parking_lot::RwLock;
use serde::Serialize;
use sha2::{Digest, Sha256};

use super::auth::{Caller, Owner};
use super::error::ApiError;
use crate::geometry::Tracer;
use crate::scene::{load_slice, samples, LightShape, Scene};

/// A registered scene: the imported geometry, its ray tracer (built on first use) and a content
/// hash of everything the hierarchy depends on except emission.
pub struct SceneEntry {
    /// The id clients use.
    pub id: String,
    /// The imported scene, without light overrides.
    pub scene: Scene,
    /// Hash of geometry and materials: part of the hierarchy cache key.
    pub content_hash: u64,
    /// True for the built-in sample scenes.
    pub sample: bool,
    /// The key that uploaded it; `None` for the samples and for uploads to an open service.
    pub owner: Option<Owner>,
    /// SHA-256 of the uploaded file: the same bytes uploaded again are the same scene.
    pub file_hash: Option<[u8; 32]>,
    tracer: OnceLock<Tracer>,
    light_names: OnceLock<BTreeSet<String>>,
}

impl SceneEntry {
    /// Wrap an imported scene.
    pub fn new(id: String, scene: Scene, sample: bool, owner: Option<Owner>) -> SceneEntry {
        let content_hash = content_hash(&scene);
        SceneEntry {
            id,
            scene,
            content_hash,
            sample,
            owner,
            file_hash: None,
            tracer: OnceLock::new(),
            light_names: OnceLock::new(),
        }
    }

    /// The entry of an uploaded `file`.
    pub fn uploaded(id: String, scene: Scene, owner: Option<Owner>, file: &[u8]) -> SceneEntry {
        SceneEntry {
            file_hash: Some(Sha256::digest(file).into()),
            ..SceneEntry::new(id, scene, false, owner)
        }
    }

    /// The names a render's `lights` may override: emitting materials and their nodes,
    /// punctual lights and their nodes, and `sky` when the scene has one.
    pub fn light_names(&self) -> &BTreeSet<String> {
        self.light_names.get_or_init(|| {
            let s = &self.scene;
            let mut names = BTreeSet::new();
            for p in s.polygons.iter().filter(|p| !p.emission.is_black()) {
                names.insert(s.material_of(p).name.clone());
                names.insert(p.node_name.clone());
            }
            for l in &s.lights {
                if l.shape.is_sky() {
                    names.insert("sky".to_string());
                }
                // A sky's parts are named `sky_zenith` and `sky_horizon`.
                names.insert(l.name.clone());
                names.insert(l.node_name.clone());
            }
            names.remove("");
            names
        })
    }

    /// The ray tracer over the scene's polygons (emission overrides do not change geometry, so
    /// one tracer serves every render of the scene).
    pub fn tracer(&self) -> &Tracer {
        self.tracer.get_or_init(|| Tracer::new(&self.scene))
    }

    /// What `GET /v1/scenes/{id}` says.
    pub fn info(&self) -> SceneInfo {
        let s = &self.scene;
        let mut emitters: BTreeMap<String, (BTreeSet<String>, [f32; 3])> = BTreeMap::new();
        for p in s.polygons.iter().filter(|p| !p.emission.is_black()) {
            let e =
                emitters.entry(s.material_of(p).name.clone()).or_insert_with(|| (BTreeSet::new(), [0.0; 3]));
            if !p.node_name.is_empty() {
                e.0.insert(p.node_name.clone());
            }
            e.1 = [p.emission.r, p.emission.g, p.emission.b];
        }
        SceneInfo {
            id: self.id.clone(),
            sample: self.sample,
            input_patches: s.polygons.len(),
            materials: s.materials.iter().map(|m| m.name.clone()).collect(),
            lights: emitters
                .into_iter()
                .map(|(material, (nodes, emission))| LightInfo {
                    material,
                    nodes: nodes.into_iter().collect(),
                    emission,
                })
                .collect(),
            punctual_lights: s
                .lights
                .iter()
                .filter_map(|l| {
                    let kind = match l.shape {
                        LightShape::Point { .. } => "point",
                        LightShape::Spot { .. } => "spot",
                        LightShape::Directional { .. } => "directional",
                        LightShape::SkyZenith | LightShape::SkyHorizon => return None,
                    };
                    Some(PunctualInfo {
                        name: l.name.clone(),
                        node: l.node_name.clone(),
                        kind,
                        intensity: [l.intensity.r, l.intensity.g, l.intensity.b],
                    })
                })
                .collect(),
            degenerate_dropped: s.degenerate_dropped,
            warnings: s.warnings.clone(),
        }
    }
}

/// Hash of polygons (corners, materials, node names) and materials, emission left out: two
/// renders that differ only in light share a hierarchy.
fn content_hash(scene: &Scene) -> u64 {
    let mut h = DefaultHasher::new();
    for p in &scene.polygons {
        for c in p.corners() {
            c.to_array().map(f32::to_bits).hash(&mut h);
        }
        p.material.0.hash(&mut h);
        p.node_name.hash(&mut h);
        p.emission.is_black().hash(&mut h);
    }
    for m in &scene.materials {
        m.name.hash(&mut h);
        [
            m.diffuse.r,
            m.diffuse.g,
            m.diffuse.b,
            m.specular.r,
            m.specular.g,
            m.specular.b,
            m.exponent,
            m.theta_bound,
        ]
        .map(f32::to_bits)
        .hash(&mut h);
    }
    h.finish()
}

/// Hash of what the hierarchy depends on in the lights that are not surfaces: their shapes and
/// which of them are dark (a sky asked for by a render is part of its key; its colour is not).
pub fn lights_hash(scene: &Scene) -> u64 {
    let mut h = DefaultHasher::new();
    for l in &scene.lights {
        format!("{:?}", l.shape).hash(&mut h);
        l.intensity.is_black().hash(&mut h);
    }
    h.finish().rotate_left(17)
}

/// An emitting material and the nodes that use it: the names a render's `lights` may override.
#[derive(Serialize)]
pub struct LightInfo {
    /// Material name.
    pub material: String,
    /// Node names of the emitting polygons.
    pub nodes: Vec<String>,
    /// Emitted radiance of the file.
    pub emission: [f32; 3],
}

/// A punctual light of the scene.
#[derive(Serialize)]
pub struct PunctualInfo {
    /// Light name.
    pub name: String,
    /// Name of the node holding it.
    pub node: String,
    /// `point`, `spot` or `directional`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Radiometric intensity of the file (W/sr, or W/m² for a directional light).
    pub intensity: [f32; 3],
}

/// The JSON description of a scene.
#[derive(Serialize)]
pub struct SceneInfo {
    /// Scene id.
    pub id: String,
    /// Built in.
    pub sample: bool,
    /// Input patches after import.
    pub input_patches: usize,
    /// Material names.
    pub materials: Vec<String>,
    /// Emitters that `lights` can override.
    pub lights: Vec<LightInfo>,
    /// Punctual lights that `lights` can override (by name or node).
    pub punctual_lights: Vec<PunctualInfo>,
    /// Degenerate triangles dropped.
    pub degenerate_dropped: usize,
    /// Import warnings.
    pub warnings: Vec<String>,
}

/// Every registered scene by id.
#[derive(Default)]
pub struct Scenes {
    map: RwLock<HashMap<String, Arc<SceneEntry>>>,
    next: AtomicU64,
}

impl Scenes {
    /// Import every sample scene under its own name; a sample that fails is logged and skipped.
    pub fn with_samples() -> Scenes {
        let scenes = Scenes::default();
        for name in samples::names() {
            let Some(bytes) = samples::get(name) else { continue };
            match load_slice(bytes) {
                Ok(scene) => scenes.insert(Arc::new(SceneEntry::new(name.to_string(), scene, true, None))),
                Err(e) => tracing::warn!("sample scene {name}: {e}"),
            }
        }
        scenes
    }

    /// Look a scene up.
    pub fn get(&self, id: &str) -> Option<Arc<SceneEntry>> {
        self.map.read().get(id).cloned()
    }

    /// Look up a scene `caller` may see: another key's scene is as absent as an unknown one.
    pub fn get_for(&self, id: &str, caller: &Caller) -> Option<Arc<SceneEntry>> {
        self.get(id).filter(|e| caller.sees(e.owner.as_ref()))
    }

    /// Run `register` with the scene `id` while holding the registry, unless the scene is gone:
    /// a render registered by `register` is seen by a `DELETE` of the scene.
    pub fn with_scene<T>(&self, entry: &Arc<SceneEntry>, register: impl FnOnce() -> T) -> Option<T> {
        let map = self.map.read();
        let current = map.get(&entry.id)?;
        Arc::ptr_eq(current, entry).then(register)
    }

    /// Register (or replace) a scene.
    pub fn insert(&self, entry: Arc<SceneEntry>) {
        self.map.write().insert(entry.id.clone(), entry);
    }

    /// Register a scene unless its id is taken; returns whether it was.
    pub fn insert_new(&self, entry: Arc<SceneEntry>) -> bool {
        let mut map = self.map.write();
        if map.contains_key(&entry.id) {
            return false;
        }
        map.insert(entry.id.clone(), entry);
        true
    }

    /// Number of scenes.
    pub fn count(&self) -> usize {
        self.map.read().len()
    }

    /// Forget scene `id` unless a queued or running job uses it (`409` naming them). A sample
    /// scene is read-only (`403`): the README's examples and every client rely on it.
    /// `busy` names the queued and running renders of a scene.
    pub fn remove_unused(
        &self,
        id: &str,
        busy: impl FnOnce(&str) -> Vec<String>,
        caller: &Caller,
    ) -> Result<(), ApiError> {
        // The write lock orders this against [`Scenes::with_scene`]: a render either was
        // registered before the check (and is named here) or finds the scene gone.
        let mut map = self.map.write();
        let entry = map.get(id).filter(|e| caller.sees(e.owner.as_ref())).ok_or_else(|| not_found(id))?;
        if entry.sample {
            return Err(ApiError::Forbidden(format!(
                "scene {id:?} is a sample scene: samples are read-only"
            )));
        }
        if caller.keyed() && entry.owner.is_none() {
            return Err(ApiError::Forbidden(format!(
                "scene {id:?} is shared by every API key: it cannot be deleted while keys are configured"
            )));
        }
        let busy = busy(id);
        if !busy.is_empty() {
            return Err(ApiError::Conflict(in_use(id, &busy)));
        }
        map.remove(id);
        Ok(())
    }

    /// Start fresh ids past `scene-{n}` (the highest of a kept record).
    pub fn continue_after(&self, n: u64) {
        self.next.fetch_max(n, Ordering::Relaxed);
    }

    /// Every scene `caller` may see, as (id, sample, input patches), sorted by id.
    pub fn listing(&self, caller: &Caller) -> Vec<(String, bool, usize)> {
        let mut ids: Vec<(String, bool, usize)> = self
            .map
            .read()
            .values()
            .filter(|e| caller.sees(e.owner.as_ref()))
            .map(|e| (e.id.clone(), e.sample, e.scene.polygons.len()))
            .collect();
        ids.sort();
        ids
    }

    /// A fresh id `scene-{n}`.
    pub fn fresh_id(&self) -> String {
        let n = self.next.fetch_add(1, Ordering::Relaxed);
        format!("scene-{}", n + 1)
    }
}

impl Scenes {
    /// The scene `caller` uploaded before from the same bytes (under `name` if given).
    pub fn same_upload(
        &self,
        hash: &[u8; 32],
        name: Option<&str>,
        caller: &Caller,
    ) -> Option<Arc<SceneEntry>> {
        let owner = caller.owner();
        self.map
            .read()
            .values()
            .filter(|e| e.file_hash.as_ref() == Some(hash) && e.owner == owner)
            .filter(|e| name.is_none_or(|n| e.id == n))
            .min_by(|a, b| a.id.cmp(&b.id))
            .cloned()
    }
}

/// The `409` of deleting a scene that `renders` (queued or running) use.
fn in_use(id: &str, renders: &[String]) -> String {
    const SHOWN: usize = 10;
    let mut names = renders.iter().take(SHOWN).map(|r| format!("{r:?}")).collect::<Vec<_>>().join(", ");
    if renders.len() > SHOWN {
        names.push_str(&format!(" and {} more", renders.len() - SHOWN));
    }
    let what = if renders.len() == 1 { "render" } else { "renders" };
    format!(
        "scene {id:?} is in use by the queued or running {what} {names}: cancel them \
         (POST /v1/renders/{{id}}/cancel) or wait until they finish"
    )
}

/// The `404` of an unknown scene.
pub fn not_found(id: &str) -> ApiError {
    ApiError::NotFound(format!("no scene with id {id:?}"))
}
