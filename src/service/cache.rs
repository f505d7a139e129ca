//! The hierarchy cache: solved hierarchies keyed by scene and refinement parameters, bounded by
//! bytes with LRU eviction. Emission is not part of the key: a render that changes only lights
//! re-gathers over the cached links ([`crate::pipeline::relight`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use moka::notification::RemovalCause;
use moka::sync::Cache;

use super::metrics::Metrics;
use crate::pipeline::{KeptView, RenderError, Solved};
use crate::rgb::Rgb;
use crate::scene::Camera;
use crate::solver::{ImportanceMode, SolverParams};

/// What a hierarchy depends on: the scene's identity and content, and every solver parameter
/// that changes refinement or gathering (not the view's sampling).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct CacheKey {
    scene: String,
    content_hash: u64,
    params: [u64; 10],
    /// With view importance, the camera and image shape the hierarchy was refined for.
    view: Option<Vec<u32>>,
}

impl CacheKey {
    /// The key of a solve of scene `scene` (with content hash `content_hash`) under `p`; with
    /// `p.importance` on, for `camera` and an image of width over height `aspect`.
    pub fn new(
        scene: &str,
        content_hash: u64,
        p: &SolverParams,
        (camera, aspect): (&Camera, f32),
    ) -> CacheKey {
        let params = [
            p.feps.to_bits() as u64,
            p.seps.to_bits() as u64,
            p.aeps.to_bits() as u64,
            p.tolerance.to_bits() as u64,
            p.max_iterations as u64,
            p.visibility_rays as u64,
            p.seed,
            p.max_elements as u64,
            p.max_triples as u64,
            p.ceps.to_bits() as u64,
        ];
        let view = (p.importance == ImportanceMode::View).then(|| {
            let mut v = vec![aspect.to_bits()];
            v.extend(camera_bits(camera));
            v
        });
        CacheKey { scene: scene.to_string(), content_hash, params, view }
    }
}

/// A camera's field of view, position and orientation, bit for bit.
fn camera_bits(camera: &Camera) -> impl Iterator<Item = u32> + '_ {
    std::iter::once(camera.yfov.to_bits()).chain(
        [camera.position, camera.forward, camera.up].into_iter().flat_map(|v| v.to_array().map(f32::to_bits)),
    )
}

/// What a kept view depends on: the very hierarchy it was computed over (its generation: a
/// kept view indexes that hierarchy's patches, so a re-solve of an evicted key, which may refine
/// differently under other emission, never matches an older view), the camera, the image size
/// and the view's sampling. Emission is not part of it: a kept view is re-lit by re-weighing
/// its terms.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ViewKey {
    generation: u64,
    view: Vec<u32>,
}

impl ViewKey {
    /// The key of the view of `camera` at `width` x `height` over the hierarchy `generation`.
    pub fn new(generation: u64, camera: &Camera, width: u32, height: u32, p: &SolverParams) -> ViewKey {
        let mut view = vec![width, height, p.spp_side, p.shadow_side, p.final_gather, p.gather_bounces];
        view.extend(camera_bits(camera));
        ViewKey { generation, view }
    }

    /// The hierarchy generation this view was computed over.
    pub fn generation(&self) -> u64 {
        self.generation
    }
}

/// A cached solve and the emission it was gathered under.
pub struct CachedSolve {
    /// The converged hierarchy.
    pub solved: Solved,
    /// Emission per input polygon at solve time.
    pub emission: Vec<Rgb>,
    /// Unique per solve: tells a hierarchy from a later re-solve of the same key.
    pub generation: u64,
}

/// Byte-bounded LRU of solved hierarchies; concurrent misses on one key solve once.
pub struct HierarchyCache {
    cache: Cache<CacheKey, Arc<CachedSolve>>,
    views: Cache<ViewKey, Arc<KeptView>>,
    generations: AtomicU64,
}

impl HierarchyCache {
    /// A cache of at most `bytes` bytes: three quarters for hierarchies, a quarter for kept
    /// views (the pixels of a view as terms over its hierarchy, re-lit without shading).
    pub fn new(bytes: u64, metrics: Arc<Metrics>) -> HierarchyCache {
        let view_metrics = metrics.clone();
        let views = Cache::builder()
            .max_capacity(bytes / 4)
            .weigher(|_k: &ViewKey, v: &Arc<KeptView>| u32::try_from(v.bytes()).unwrap_or(u32::MAX))
            .eviction_listener(move |_k, _v, cause| {
                if cause == RemovalCause::Size {
                    view_metrics.cache_evictions.fetch_add(1, Ordering::Relaxed);
                }
            })
            .build();
        let cache = Cache::builder()
            .max_capacity(bytes - bytes / 4)
            .weigher(|_k: &CacheKey, v: &Arc<CachedSolve>| {
                u32::try_from(v.solved.hierarchy.bytes()).unwrap_or(u32::MAX)
            })
            .eviction_listener(move |_k, _v, cause| {
                if cause == RemovalCause::Size {
                    metrics.cache_evictions.fetch_add(1, Ordering::Relaxed);
                }
            })
            .build();
        HierarchyCache { cache, views, generations: AtomicU64::new(0) }
    }

    /// The kept view for `key`, if any.
    pub fn view(&self, key: &ViewKey) -> Option<Arc<KeptView>> {
        self.views.get(key)
    }

    /// Keep a view.
    pub fn keep_view(&self, key: ViewKey, view: Arc<KeptView>) {
        self.views.insert(key, view);
    }

    /// The cached solve for `key`, or the result of `solve` (the solution and the emission it
    /// was gathered under; run once for concurrent callers).
    pub fn get_or_solve(
        &self,
        key: CacheKey,
        solve: impl FnOnce() -> Result<(Solved, Vec<Rgb>), RenderError>,
    ) -> Result<Arc<CachedSolve>, Arc<RenderError>> {
        self.cache.try_get_with(key, || {
            let (solved, emission) = solve()?;
            let generation = self.generations.fetch_add(1, Ordering::Relaxed);
            Ok(Arc::new(CachedSolve { solved, emission, generation }))
        })
    }

    /// Bytes held, hierarchies and kept views (approximate: eviction is applied lazily).
    pub fn bytes(&self) -> u64 {
        self.cache.run_pending_tasks();
        self.views.run_pending_tasks();
        self.cache.weighted_size() + self.views.weighted_size()
    }

    /// Entries held.
    pub fn entries(&self) -> u64 {
        self.cache.entry_count()
    }
}
