//! What a scene record and a render record hold ([`super::store`] keeps the files), and how the
//! service comes back from them at start.
//!
//! A scene record is its id, its owner and the uploaded file as sent: at start it is imported
//! again, so a record never depends on the importer's internal types. A render record is its
//! status as `GET /v1/renders/{id}` answers it (the statistics included), its owner, the request
//! as submitted, and its images. A render is written when it is submitted and again when it
//! reaches a terminal state, before a client can see that state; one found queued or running at
//! start was cut off by a stop and comes back `failed`, saying so.

use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::body::Bytes;
use serde::{Deserialize, Serialize};

use super::auth::Owner;
use super::job::{Job, JobOutput, JobView, Source, Status};
use super::request::RenderRequest;
use super::scenes::{SceneEntry, Scenes};
use super::store::{Kind, Store, StoreError};
use super::Limits;
use crate::scene::load_slice;

/// Milliseconds since the Unix epoch of `t` (0 before it).
pub fn unix_ms(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

#[derive(Serialize, Deserialize)]
struct SceneHeader {
    id: String,
    #[serde(default)]
    owner: Option<Owner>,
}

/// Keep an uploaded scene: its id, its owner and the file as sent.
pub fn save_scene(store: &Store, id: &str, owner: Option<Owner>, file: &[u8]) -> Result<(), StoreError> {
    let header = SceneHeader { id: id.to_string(), owner };
    let header = serde_json::to_vec(&header)?;
    store.save(Kind::Scene, id, &[&header, file])
}

#[derive(Serialize, Deserialize)]
struct RenderHeader {
    view: JobView,
    /// The key that submitted it.
    #[serde(default)]
    owner: Option<Owner>,
    /// The request as submitted, in records written before the status held it (one without
    /// either restores without its mesh picture).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    request: Option<serde_json::Value>,
    /// When it reached its terminal state.
    #[serde(default)]
    finished_unix_ms: Option<u64>,
}

/// Keep `job` as `view` says it is (with its images once done, and the mesh picture if drawn).
/// A deleted render's record is not written again.
pub fn save_render(
    store: &Store,
    job: &Job,
    view: &JobView,
    images: Option<&Images>,
) -> Result<(), StoreError> {
    if !store.is_persistent() {
        return Ok(());
    }
    // Held while writing: a DELETE waits for the write, then removes what it wrote.
    let Some(_kept) = job.record_guard() else { return Ok(()) };
    let finished_unix_ms =
        view.status.is_terminal().then(|| unix_ms(job.finished_wall().unwrap_or_else(SystemTime::now)));
    let header =
        RenderHeader { view: view.clone(), owner: job.owner.clone(), request: None, finished_unix_ms };
    let header = serde_json::to_vec(&header)?;
    let empty: &[u8] = &[];
    let (png, exr, mesh) = images
        .map_or((empty, empty, empty), |i| (&i.png[..], &i.exr[..], i.mesh.as_deref().unwrap_or(empty)));
    store.save(Kind::Render, &job.id, &[&header, png, exr, mesh])
}

/// The encoded images of a finished render, as a record holds them.
pub struct Images {
    /// sRGB PNG.
    pub png: Bytes,
    /// Linear OpenEXR.
    pub exr: Bytes,
    /// The mesh picture, once drawn.
    pub mesh: Option<Bytes>,
}

impl Images {
    /// The images of `out`.
    pub fn of(out: &JobOutput) -> Images {
        Images { png: out.png.clone(), exr: out.exr.clone(), mesh: out.mesh_png.get().cloned() }
    }
}

/// The number in an id of the form `{prefix}{n}` or `{prefix}{n}-...`.
pub fn id_number(id: &str, prefix: &str) -> Option<u64> {
    let rest = id.strip_prefix(prefix)?;
    rest.split('-').next()?.parse().ok()
}

/// The largest `n` of the record ids of `kind` named `{prefix}{n}...`: fresh ids start past it,
/// so no new record overwrites one, readable or not.
pub fn highest_id(store: &Store, kind: Kind, prefix: &str) -> u64 {
    store.ids(kind).iter().filter_map(|id| id_number(id, prefix)).max().unwrap_or(0)
}

/// Why a record that reads back whole is not restored.
#[derive(Debug, thiserror::Error)]
enum Refused {
    #[error("{found} parts, a {kind} has {has}")]
    Parts { found: usize, kind: &'static str, has: usize },
    #[error("its header: {0}")]
    Header(#[from] serde_json::Error),
    #[error("it names {kind} {named:?}, its file {file:?}")]
    OtherId { kind: &'static str, named: String, file: String },
    #[error("the import panicked")]
    ImportPanicked,
    #[error("glTF import failed: {0}")]
    Import(#[from] crate::scene::SceneError),
    #[error("a done render without both images")]
    DoneWithoutImages,
}

/// Every kept scene, imported again; one that fails is skipped with a warning.
pub fn restore_scenes(store: &Store) -> Vec<Arc<SceneEntry>> {
    let mut restored = Vec::new();
    for record in store.load(Kind::Scene) {
        match scene_of(&record.id, &record.parts) {
            Ok(entry) => restored.push(Arc::new(entry)),
            Err(why) => store.skip(Kind::Scene, &record.id, &why),
        }
    }
    restored
}

fn scene_of(id: &str, parts: &[Vec<u8>]) -> Result<SceneEntry, Refused> {
    let [header, file] = parts else {
        return Err(Refused::Parts { found: parts.len(), kind: "scene", has: 2 });
    };
    let header: SceneHeader = serde_json::from_slice(header)?;
    if header.id != id {
        return Err(Refused::OtherId { kind: "scene", named: header.id, file: id.to_string() });
    }
    let imported = std::panic::catch_unwind(|| load_slice(file)).map_err(|_| Refused::ImportPanicked)?;
    let scene = imported?;
    Ok(SceneEntry::uploaded(id.to_string(), scene, header.owner, file))
}

/// Every kept render, with its scene from `scenes` when it is still there; a render cut off by
/// a stop comes back `failed` (and is written so), one past its expiry is deleted, and one
/// that does not read is skipped with a warning.
pub fn restore_renders(store: &Store, scenes: &Scenes, limits: &Limits) -> Vec<Arc<Job>> {
    let now = (Instant::now(), SystemTime::now());
    let mut restored = Vec::new();
    for record in store.load(Kind::Render) {
        match job_of(&record.id, &record.parts, scenes, limits, now) {
            Ok(Some((job, rewrite))) => {
                if rewrite {
                    let images = job.output.get().map(Images::of);
                    if let Err(e) = save_render(store, &job, &job.view(), images.as_ref()) {
                        tracing::warn!(render = %job.id, "cannot rewrite the record: {e}");
                    }
                }
                restored.push(job);
            }
            Ok(None) => store.delete(Kind::Render, &record.id),
            Err(why) => store.skip(Kind::Render, &record.id, &why),
        }
    }
    restored
}

/// The job of a render record and whether its record must be rewritten (`None`: expired).
fn job_of(
    id: &str,
    parts: &[Vec<u8>],
    scenes: &Scenes,
    limits: &Limits,
    (now, wall): (Instant, SystemTime),
) -> Result<Option<(Arc<Job>, bool)>, Refused> {
    let [header, png, exr, mesh] = parts else {
        return Err(Refused::Parts { found: parts.len(), kind: "render", has: 4 });
    };
    let header: RenderHeader = serde_json::from_slice(header)?;
    let mut view = header.view;
    if view.id != id {
        return Err(Refused::OtherId { kind: "render", named: view.id, file: id.to_string() });
    }
    if view.request.is_none() {
        view.request.clone_from(&header.request);
    }
    let cut_off = !view.status.is_terminal();
    if cut_off {
        // Records are written at submission and at the end only: queued and running look alike.
        view.error = Some("the service restarted before the render finished: submit it again".into());
        view.status = Status::Failed;
        view.stats = None;
    }
    let age = match header.finished_unix_ms {
        Some(ms) if !cut_off => {
            wall.duration_since(UNIX_EPOCH + Duration::from_millis(ms)).unwrap_or_default()
        }
        _ => Duration::ZERO,
    };
    if age >= limits.finished_ttl {
        return Ok(None);
    }
    let output = match (view.status, png.is_empty(), exr.is_empty()) {
        (Status::Done, false, false) => Some(JobOutput::restored(
            Bytes::from(png.clone()),
            Bytes::from(exr.clone()),
            (!mesh.is_empty()).then(|| Bytes::from(mesh.clone())),
        )),
        (Status::Done, _, _) => return Err(Refused::DoneWithoutImages),
        _ => None,
    };
    let source = source_of(&view.scene, view.request.as_ref(), scenes, limits);
    let finished = (now.checked_sub(age).unwrap_or(now), wall.checked_sub(age).unwrap_or(wall));
    let job = Job::restored(view, header.owner, source, output, finished);
    Ok(Some((Arc::new(job), cut_off)))
}

/// The scene and settings a restored render was made from, when the scene is still there and
/// the request still passes today's limits: what drawing its mesh picture needs.
fn source_of(
    scene: &str,
    request: Option<&serde_json::Value>,
    scenes: &Scenes,
    limits: &Limits,
) -> Option<Source> {
    let scene = scenes.get(scene)?;
    let request = RenderRequest::deserialize(request?).ok()?;
    let settings = request.settings(limits, &scene.scene).ok()?;
    Some(Source { scene, settings })
}
