//! The worker threads that run render jobs, and how a job reaches its terminal state.
//!
//! Jobs run on dedicated threads (never on the async runtime); the solver reports progress and
//! polls cancellation through [`Progress`], which writes into the job's watch channel.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use axum::body::Bytes;
use parking_lot::Mutex;

use super::cache::{CacheKey, HierarchyCache, ViewKey};
use super::job::{rfc3339, terminate, Job, JobOutput, MadeFrom, Source, Status};
use super::metrics::Metrics;
use super::progress::JobProgressModel;
use super::queue::Queue;
use super::records::{self, Images};
use super::scenes::{lights_hash, SceneEntry};
use super::store::Store;
use crate::pipeline::{
    apply_lights, relight, solve_for_render, view_scene_keeping, RenderError, RenderSettings, Stats,
};
use crate::scene::Scene;
use crate::solver::{Phase, Progress, SolveError};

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
            let solved = solve_for_render(&scene, tracer, settings, progress)?;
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
    let camera = settings.eye(&scene).0.clone();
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
    CacheKey::new(&entry.id, entry.content_hash ^ lights_hash(lit), &settings.params, settings.eye(lit))
}
