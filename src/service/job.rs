//! A render job as the service holds it: its life state, the status clients read, its
//! request and source, its images once done, and its cancellation. A leaf: the registry
//! ([`super::jobs`]), the worker pool ([`super::workers`]) and the records build on it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Instant, SystemTime};

use axum::body::Bytes;
use parking_lot::Mutex;
use serde::{Deserialize, Serialize};
use tokio::sync::watch;

use super::auth::Owner;
use super::cache::{CacheKey, ViewKey};
use super::progress::ProgressView;
use super::scenes::SceneEntry;
use super::store::Store;
use crate::pipeline::{RenderSettings, Stats};
use crate::scene::Camera;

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
    cancel: AtomicBool,
    cancel_reason: OnceLock<String>,
    pub(super) state: watch::Sender<JobView>,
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
            request,
            created: Some(rfc3339(SystemTime::now())),
            started: None,
            finished: None,
        };
        Job {
            id,
            owner,
            source: Some(Source { scene, settings }),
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

    pub(super) fn cancel_requested(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Move to a terminal state at `when` unless already in one; returns whether it did.
    pub(super) fn finish(
        &self,
        status: Status,
        stats: Option<Stats>,
        error: Option<String>,
        when: SystemTime,
    ) -> bool {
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
pub(super) fn terminate(
    v: &mut JobView,
    status: Status,
    stats: Option<Stats>,
    error: Option<String>,
    when: SystemTime,
) {
    v.status = status;
    v.finished = Some(rfc3339(when));
    v.stats = stats;
    v.error = error;
    if status == Status::Done {
        v.progress.fraction = 1.0;
    }
}
