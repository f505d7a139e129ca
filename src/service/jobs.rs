//! Render jobs: shared state, the bounded queue and the worker threads that run them.
//!
//! Jobs run on dedicated threads (never on the async runtime); the solver reports progress and
//! polls cancellation through [`Progress`], which writes into the job's watch channel.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant, SystemTime};

use axum::body::Bytes;
use parking_lot::Mutex;
use serde::{Deserialize, Serialize};
use tokio::sync::watch;

use super::auth::Owner;
use super::cache::{CacheKey, HierarchyCache, ViewKey};
use super::metrics::Metrics;
use super::progress::{JobProgressModel, ProgressView};
use super::queue::Queue;
use super::records::{self, Images};
use super::scenes::{lights_hash, SceneEntry};
use super::store::Store;
use crate::pipeline::{
    apply_lights, relight, solve_scene, view_scene_keeping, RenderError, RenderSettings, Stats,
};
use crate::scene::{Camera, Scene};
use crate::solver::{Phase, Progress, SolveError};

/// Where a job is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Waiting for a worker.
    Queued,
    /// On a worker.
    Running,
    /// Finished with images.
    Done,
    /// Stopped by an error, a timeout or a panic.
    Failed,
    /// Stopped by the client.
    Cancelled,
}

impl Status {
    /// Every state, for the metrics.
    pub const ALL: [Status; 5] =
        [Status::Queued, Status::Running, Status::Done, Status::Failed, Status::Cancelled];

    /// True once the job can change no more.
    pub fn is_terminal(self) -> bool {
        matches!(self, Status::Done | Status::Failed | Status::Cancelled)
    }

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Status::Queued => "queued",
            Status::Running => "running",
            Status::Done => "done",
            Status::Failed => "failed",
            Status::Cancelled => "cancelled",
        }
    }
}

/// The status body of `GET /v1/renders/{id}` (and of each server-sent event, and of a render
/// record on disk).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JobView {
    /// Render id.
    pub id: String,
    /// Scene id.
    pub scene: String,
    /// Life state.
    pub status: Status,
    /// Progress of the whole job.
    pub progress: ProgressView,
    /// The statistics contract, once done.
    pub stats: Option<Stats>,
    /// Why the job failed or was cancelled.
    pub error: Option<String>,
    /// The request as submitted (validated, so bounded by the service's limits).
    #[serde(default)]
    pub request: Option<serde_json::Value>,
    /// When it was submitted, started on a worker and reached a terminal state (RFC 3339).
    #[serde(default)]
    pub created: Option<String>,
    /// See `created`.
    #[serde(default)]
    pub started: Option<String>,
    /// See `created`.
    #[serde(default)]
    pub finished: Option<String>,
}

/// `t` as an RFC 3339 time in UTC, to the millisecond.
pub fn rfc3339(t: SystemTime) -> String {
    humantime::format_rfc3339_millis(t).to_string()
}

/// Encoded results of a finished job.
pub struct JobOutput {
    /// sRGB PNG.
    pub png: Bytes,
    /// Linear OpenEXR.
    pub exr: Bytes,
    /// PNG of the element mesh over the image, drawn on its first request
    /// ([`super::mesh`]): most clients never ask for it, so jobs do not pay for it.
    pub mesh_png: tokio::sync::OnceCell<Bytes>,
    /// What the image was made from; `None` for a render restored from disk (its hierarchy
    /// and view are no longer cached).
    pub made_from: Option<MadeFrom>,
}

/// The hierarchy and view an image was made from, to find them again in the cache.
pub struct MadeFrom {
    /// The hierarchy.
    pub key: CacheKey,
    /// The kept view.
    pub view_key: ViewKey,
    /// The camera of the view.
    pub camera: Camera,
}

impl JobOutput {
    /// The images of a render restored from disk.
    pub fn restored(png: Bytes, exr: Bytes, mesh_png: Option<Bytes>) -> JobOutput {
        let cell = tokio::sync::OnceCell::new_with(mesh_png);
        JobOutput { png, exr, mesh_png: cell, made_from: None }
    }

    /// Bytes of encoded images held.
    pub fn bytes(&self) -> u64 {
        (self.png.len() + self.exr.len() + self.mesh_png.get().map_or(0, Bytes::len)) as u64
    }
}

/// What a job renders: the scene (held even if it is deleted meanwhile) and the settings.
pub struct Source {
    /// The scene.
    pub scene: Arc<SceneEntry>,
    /// What to render.
    pub settings: RenderSettings,
}

/// One render job.
pub struct Job {
    /// Render id.
    pub id: String,
    /// The key that submitted it; `None` on an open service.
    pub owner: Option<Owner>,
    /// What it renders; `None` only for a render restored from disk whose scene is gone (or
    /// whose request today's limits refuse): its images stay, its mesh cannot be drawn.
    pub source: Option<Source>,
    /// The request as submitted, kept in the render's record.
    pub request: Option<serde_json::Value>,
    cancel: AtomicBool,
    cancel_reason: OnceLock<String>,
    state: watch::Sender<JobView>,
    /// Images, once done.
    pub output: OnceLock<JobOutput>,
    /// When it reached a terminal state, by the monotonic clock (for expiry) and the wall
    /// clock (for the record).
    finished_at: Mutex<Option<(Instant, SystemTime)>>,
    /// Set by a `DELETE`: its record is gone and is not written again.
    deleted: AtomicBool,
    /// Orders writes of the record against its deletion.
    record: Mutex<()>,
}

impl Job {
    /// A queued job of `request`.
    pub fn new(
        id: String,
        owner: Option<Owner>,
        scene: Arc<SceneEntry>,
        settings: RenderSettings,
        request: Option<serde_json::Value>,
    ) -> Job {
        let view = JobView {
            id: id.clone(),
            scene: scene.id.clone(),
            status: Status::Queued,
            progress: ProgressView::queued(),
            stats: None,
            error: None,
            request: request.clone(),
            created: Some(rfc3339(SystemTime::now())),
            started: None,
            finished: None,
        };
        Job {
            id,
            owner,
            source: Some(Source { scene, settings }),
            request,
            cancel: AtomicBool::new(false),
            cancel_reason: OnceLock::new(),
            state: watch::channel(view).0,
            output: OnceLock::new(),
            finished_at: Mutex::new(None),
            deleted: AtomicBool::new(false),
            record: Mutex::new(()),
        }
    }

    /// A finished job read back from its record ([`records`]), finished at `finished`.
    pub fn restored(
        view: JobView,
        owner: Option<Owner>,
        source: Option<Source>,
        request: Option<serde_json::Value>,
        output: Option<JobOutput>,
        finished: (Instant, SystemTime),
    ) -> Job {
        let cell = OnceLock::new();
        if let Some(out) = output {
            let _ = cell.set(out);
        }
        Job {
            id: view.id.clone(),
            owner,
            source,
            request,
            cancel: AtomicBool::new(false),
            cancel_reason: OnceLock::new(),
            state: watch::channel(view).0,
            output: cell,
            finished_at: Mutex::new(Some(finished)),
            deleted: AtomicBool::new(false),
            record: Mutex::new(()),
        }
    }

    /// The current status.
    pub fn view(&self) -> JobView {
        self.state.borrow().clone()
    }

    /// A receiver of status updates (server-sent events).
    pub fn subscribe(&self) -> watch::Receiver<JobView> {
        self.state.subscribe()
    }

    /// Ask the job to stop, saying why (the first reason given stays); a queued job is
    /// cancelled at once by the caller's queue removal.
    pub fn request_cancel(&self, reason: &str) {
        let _ = self.cancel_reason.set(reason.to_string());
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Why the job was asked to stop.
    pub fn cancel_reason(&self) -> String {
        self.cancel_reason.get().cloned().unwrap_or_else(|| "cancelled".into())
    }

    fn cancel_requested(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Move to a terminal state at `when` unless already in one; returns whether it did.
    fn finish(&self, status: Status, stats: Option<Stats>, error: Option<String>, when: SystemTime) -> bool {
        let changed = self.state.send_if_modified(|v| {
            if v.status.is_terminal() {
                return false;
            }
            terminate(v, status, stats, error, when);
            true
        });
        if changed {
            *self.finished_at.lock() = Some((Instant::now(), when));
        }
        changed
    }

    /// Leave to write the job's record, held while writing; `None` once it is deleted.
    pub fn record_guard(&self) -> Option<parking_lot::MutexGuard<'_, ()>> {
        let guard = self.record.lock();
        (!self.deleted.load(Ordering::SeqCst)).then_some(guard)
    }

    /// Delete the job's record (and images) from `store`, after any write under way; no
    /// write follows.
    pub fn delete_record(&self, store: &Store) {
        let _guard = self.record.lock();
        self.deleted.store(true, Ordering::SeqCst);
        store.delete(super::store::Kind::Render, &self.id);
    }

    /// When the job reached a terminal state.
    pub fn finished_at(&self) -> Option<Instant> {
        self.finished_at.lock().map(|f| f.0)
    }

    /// When the job reached a terminal state, by the wall clock.
    pub fn finished_wall(&self) -> Option<SystemTime> {
        self.finished_at.lock().map(|f| f.1)
    }
}

/// `v` in the terminal state `status`.
fn terminate(v: &mut JobView, status: Status, stats: Option<Stats>, error: Option<String>, when: SystemTime) {
    v.status = status;
    v.finished = Some(rfc3339(when));
    v.stats = stats;
    v.error = error;
    if status == Status::Done {
        v.progress.fraction = 1.0;
    }
}

/// Move `job` to a terminal state (with `output` once done) unless it is in one; returns
/// whether it did. Its record is written first: a state a client has seen survives a restart.
/// Only the job's owner of the moment calls this (its worker, or whoever took it off the
/// queue), so no other state can slip in between the record and the change.
pub fn settle(
    job: &Job,
    store: &Store,
    status: Status,
    stats: Option<Stats>,
    error: Option<String>,
    output: Option<JobOutput>,
) -> bool {
    let mut view = job.view();
    if view.status.is_terminal() {
        return false;
    }
    let when = SystemTime::now();
    terminate(&mut view, status, stats.clone(), error.clone(), when);
    let images = output.as_ref().map(Images::of);
    if let Err(e) = records::save_render(store, job, &view, images.as_ref()) {
        tracing::error!(render = %job.id, "the render's record is not kept: {e}");
    }
    if let Some(out) = output {
        let _ = job.output.set(out);
    }
    let seconds = stats.as_ref().map(|s| s.timings_s.total);
    let changed = job.finish(status, stats, error.clone(), when);
    if changed {
        let why = error.as_deref().unwrap_or("");
        match status {
            Status::Failed => tracing::warn!(render = %job.id, seconds, error = why, "render failed"),
            Status::Cancelled => tracing::info!(render = %job.id, reason = why, "render cancelled"),
            _ => tracing::info!(render = %job.id, status = status.name(), seconds, "render finished"),
        }
    }
    changed
}

/// The solver's view of a job: progress into the watch channel, cancellation from the flag or
/// the deadline.
struct JobProgress<'a> {
    job: &'a Job,
    deadline: Instant,
    model: Mutex<JobProgressModel>,
}

impl Progress for JobProgress<'_> {
    fn report(&self, phase: Phase, fraction: f32) {
        let Some(view) = self.model.lock().report(phase, fraction) else { return };
        self.job.state.send_if_modified(|v| {
            if v.status != Status::Running || view.fraction < v.progress.fraction {
                return false;
            }
            v.progress = view;
            true
        });
    }

    fn cancelled(&self) -> bool {
        self.job.cancel_requested() || Instant::now() >= self.deadline
    }
}

/// Every job by id, with the expiry of finished ones.
pub struct Jobs {
    map: Mutex<HashMap<String, Arc<Job>>>,
    next: AtomicU64,
    ttl: Duration,
    max_finished: usize,
    max_bytes: u64,
}

impl Jobs {
    /// A registry that forgets finished jobs after `ttl` and keeps at most `max_finished`
    /// holding at most `max_bytes` of images.
    pub fn new(ttl: Duration, max_finished: usize, max_bytes: u64) -> Jobs {
        Jobs { map: Mutex::new(HashMap::new()), next: AtomicU64::new(0), ttl, max_finished, max_bytes }
    }

    /// Start fresh ids past `n` (the highest number of a kept record).
    pub fn continue_after(&self, n: u64) {
        self.next.fetch_max(n, Ordering::Relaxed);
    }

    /// A new, unique render id.
    pub fn fresh_id(&self) -> String {
        let n = self.next.fetch_add(1, Ordering::Relaxed) + 1;
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        format!("r{n}-{:08x}", nanos ^ (n as u32).wrapping_mul(0x9e37_79b9))
    }

    /// Register a job.
    pub fn insert(&self, job: Arc<Job>) {
        self.map.lock().insert(job.id.clone(), job);
    }

    /// Forget a job (a refused submission, a deleted render); returns it.
    pub fn remove(&self, id: &str) -> Option<Arc<Job>> {
        self.map.lock().remove(id)
    }

    /// Look a job up.
    pub fn get(&self, id: &str) -> Option<Arc<Job>> {
        self.map.lock().get(id).cloned()
    }

    /// Every job, newest id order not guaranteed.
    pub fn all(&self) -> Vec<Arc<Job>> {
        self.map.lock().values().cloned().collect()
    }

    /// Jobs not yet in a terminal state (once the queue is closed: the jobs on a worker).
    pub fn unfinished(&self) -> Vec<Arc<Job>> {
        self.map.lock().values().filter(|j| !j.state.borrow().status.is_terminal()).cloned().collect()
    }

    /// Ids of the queued and running jobs of scene `scene`, sorted.
    pub fn using_scene(&self, scene: &str) -> Vec<String> {
        let mut ids: Vec<String> = self
            .map
            .lock()
            .values()
            .filter(|j| {
                let v = j.state.borrow();
                v.scene == scene && !v.status.is_terminal()
            })
            .map(|j| j.id.clone())
            .collect();
        ids.sort();
        ids
    }

    /// Jobs per state.
    pub fn counts(&self) -> Vec<(&'static str, usize)> {
        let views: Vec<Status> = self.map.lock().values().map(|j| j.state.borrow().status).collect();
        Status::ALL.iter().map(|s| (s.name(), views.iter().filter(|v| *v == s).count())).collect()
    }

    /// Drop finished jobs past their time, then the oldest beyond the count and byte bounds;
    /// returns the ids dropped.
    pub fn prune(&self) -> Vec<String> {
        let now = Instant::now();
        let mut map = self.map.lock();
        let mut dropped = Vec::new();
        map.retain(|id, j| {
            let keep = j.finished_at().is_none_or(|t| now.duration_since(t) < self.ttl);
            if !keep {
                dropped.push(id.clone());
            }
            keep
        });
        let mut finished: Vec<(Instant, String, u64)> = map
            .values()
            .filter_map(|j| {
                let bytes = j.output.get().map_or(0, JobOutput::bytes);
                j.finished_at().map(|t| (t, j.id.clone(), bytes))
            })
            .collect();
        finished.sort();
        let mut count = finished.len();
        let mut bytes: u64 = finished.iter().map(|f| f.2).sum();
        for (_, id, b) in &finished {
            if count <= self.max_finished && bytes <= self.max_bytes {
                break;
            }
            map.remove(id);
            dropped.push(id.clone());
            count -= 1;
            bytes -= b;
        }
        dropped
    }

    /// Bytes of images the finished jobs hold.
    pub fn finished_bytes(&self) -> u64 {
        self.map.lock().values().filter_map(|j| j.output.get()).map(JobOutput::bytes).sum()
    }
}

/// What the workers share.
pub struct WorkerContext {
    /// Waiting jobs.
    pub queue: Arc<Queue>,
    /// Solved hierarchies.
    pub cache: Arc<HierarchyCache>,
    /// Counters.
    pub metrics: Arc<Metrics>,
    /// Most time a job may run.
    pub job_timeout: Duration,
    /// Where finished jobs are kept.
    pub store: Arc<Store>,
}

/// Start `n` worker threads.
pub fn spawn_workers(n: usize, ctx: Arc<WorkerContext>) -> Result<(), String> {
    for i in 0..n {
        let ctx = ctx.clone();
        std::thread::Builder::new()
            .name(format!("trirad-worker-{i}"))
            .spawn(move || loop {
                let job = ctx.queue.pop();
                run(&job, &ctx);
            })
            .map_err(|e| format!("cannot start worker thread: {e}"))?;
    }
    Ok(())
}

/// A solver error as a job's failure reason; a service limit is named with its flag.
fn failure(e: &RenderError) -> String {
    match e {
        RenderError::Solve(SolveError::Limit { what, .. }) => {
            let flag = if *what == "elements" {
                "--max-elements, TRIRAD_MAX_ELEMENTS"
            } else if what.contains("memory") {
                "--max-job-memory-mb, or the share of --max-memory-mb beside --cache-mb and \
                 --finished-mb a worker gets"
            } else {
                "--max-triples, TRIRAD_MAX_TRIPLES"
            };
            format!("{e} (the service's limit per job: {flag})")
        }
        RenderError::Solve(SolveError::ProcessMemory { .. }) => {
            format!("{e} (the service's budget: --max-memory-mb, TRIRAD_MAX_MEMORY_MB)")
        }
        e => e.to_string(),
    }
}

/// The message of a job stopped by its deadline.
pub fn time_limit_message(limit: Duration) -> String {
    format!(
        "the job passed its time limit of {} s (--job-timeout-s, TRIRAD_JOB_TIMEOUT_S)",
        limit.as_secs_f64()
    )
}

/// Run one job to a terminal state; a panic fails the job, not the worker.
fn run(job: &Job, ctx: &WorkerContext) {
    let store = &ctx.store;
    if job.cancel_requested() {
        settle(job, store, Status::Cancelled, None, Some(job.cancel_reason()), None);
        return;
    }
    job.state.send_modify(|v| {
        v.status = Status::Running;
        v.started = Some(rfc3339(SystemTime::now()));
    });
    let passes = job.source.as_ref().map_or(1, |s| s.settings.params.refine_passes);
    let progress = JobProgress {
        job,
        deadline: Instant::now() + ctx.job_timeout,
        model: Mutex::new(JobProgressModel::new(passes)),
    };
    let result = catch_unwind(AssertUnwindSafe(|| render(job, ctx, &progress)));
    match result {
        Ok(Ok((stats, output))) => {
            settle(job, store, Status::Done, Some(stats), None, Some(output));
        }
        Ok(Err(RenderError::Solve(SolveError::Cancelled))) if job.cancel_requested() => {
            settle(job, store, Status::Cancelled, None, Some(job.cancel_reason()), None);
        }
        Ok(Err(RenderError::Solve(SolveError::Cancelled))) => {
            settle(job, store, Status::Failed, None, Some(time_limit_message(ctx.job_timeout)), None);
        }
        Ok(Err(e)) => {
            settle(job, store, Status::Failed, None, Some(failure(&e)), None);
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            tracing::error!(job = %job.id, panic = %what, "render panicked");
            let error = Some("internal error: the render panicked".to_string());
            settle(job, store, Status::Failed, None, error, None);
        }
    }
}

/// The render itself: the cached (or fresh) solve, a relight when the emission differs, the view.
fn render(job: &Job, ctx: &WorkerContext, progress: &JobProgress) -> Result<(Stats, JobOutput), RenderError> {
    let t0 = Instant::now();
    let Source { scene: entry, settings } =
        job.source.as_ref().ok_or_else(|| RenderError::Invalid("the render has no scene".into()))?;
    let mut scene = entry.scene.clone();
    let unmatched = apply_lights(&mut scene, settings);
    let tracer = entry.tracer();
    let emission: Vec<_> =
        scene.polygons.iter().map(|p| p.emission).chain(scene.lights.iter().map(|l| l.intensity)).collect();
    let key = cache_key(entry, &scene, settings);
    let mut miss = false;
    let cached = loop {
        let res = ctx.cache.get_or_solve(key.clone(), || {
            miss = true;
            let solved = solve_scene(&scene, tracer, &settings.params, progress)?;
            ctx.metrics.observe_solve(solved.report.refine_s + solved.report.gather_s);
            Ok((solved, emission.clone()))
        });
        match res {
            Ok(c) => break c,
            // Another job's solve of this key was cancelled: solve it ourselves.
            Err(e) if *e == RenderError::Solve(SolveError::Cancelled) && !progress.cancelled() => continue,
            Err(e) => return Err((*e).clone()),
        }
    };
    let relit;
    let solved = if cached.emission == emission {
        &cached.solved
    } else {
        relit = relight(&scene, &cached.solved, &settings.params, progress)?;
        &relit
    };
    let mut settings = settings.clone();
    settings.mesh = false;
    // A view already computed over this very hierarchy (its generation), camera and size is
    // re-weighed under the (possibly re-lit) solution: no rays, no shading.
    let camera = settings.camera.clone().unwrap_or_else(|| scene.camera.clone());
    let view_key =
        ViewKey::new(cached.generation, &camera, settings.width, settings.height, &settings.params);
    let mut out = match ctx.cache.view(&view_key) {
        Some(kept) => {
            ctx.metrics.views_reused.fetch_add(1, Ordering::Relaxed);
            kept.relit(solved)
        }
        None => {
            let (out, kept) = view_scene_keeping(&scene, tracer, solved, &settings, progress)?;
            ctx.cache.keep_view(view_key.clone(), Arc::new(kept));
            out
        }
    };
    let counter = if miss { &ctx.metrics.cache_misses } else { &ctx.metrics.cache_hits };
    counter.fetch_add(1, Ordering::Relaxed);
    if !miss {
        out.stats.cache = "hit".into();
        out.stats.timings_s.refine = 0.0;
        if std::ptr::eq(solved, &cached.solved) {
            out.stats.timings_s.gather = 0.0;
        }
    }
    out.stats.warnings.extend(unmatched.iter().map(|name| crate::pipeline::unmatched_light(name)));
    out.stats.timings_s.total = t0.elapsed().as_secs_f64();
    let enc =
        |e: crate::render::image::ImageError| RenderError::Invalid(format!("image encoding failed: {e}"));
    let output = JobOutput {
        png: Bytes::from(out.image.exposed(settings.exposure).png_bytes().map_err(enc)?),
        exr: Bytes::from(out.image.exr_bytes().map_err(enc)?),
        mesh_png: tokio::sync::OnceCell::new(),
        made_from: Some(MadeFrom { key, view_key, camera }),
    };
    Ok((out.stats, output))
}

/// The cache key of a render of `entry` under `settings`, `lit` the scene with the render's
/// lights applied.
pub fn cache_key(entry: &SceneEntry, lit: &Scene, settings: &RenderSettings) -> CacheKey {
    CacheKey::new(&entry.id, entry.content_hash ^ lights_hash(lit), &settings.params)
}
