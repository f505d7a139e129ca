//! The `/v1/renders` routes: submit, poll, fetch images, cancel, follow events.

use std::convert::Infallible;
use std::sync::atomic::Ordering;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;

use super::auth::Caller;
use super::jobs::{settle, Job, JobView, Status};
use super::queue::Refused;
use super::records::save_render;
use super::request::RenderRequest;
use super::store::Kind as RecordKind;
use super::{ApiError, AppState};

/// `POST /v1/renders`: validate, queue, answer `202` with the status.
pub async fn create(
    State(state): State<AppState>,
    caller: Caller,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    if let Some(ct) = headers.get(header::CONTENT_TYPE) {
        let ct = ct.to_str().unwrap_or("").split(';').next().unwrap_or("").trim().to_ascii_lowercase();
        if ct != "application/json" && !ct.ends_with("+json") {
            return Err(ApiError::UnsupportedMediaType(format!(
                "content type {ct:?} is not accepted: send application/json"
            )));
        }
    }
    if state.draining.load(std::sync::atomic::Ordering::SeqCst) {
        return Err(shutting_down());
    }
    let body = body.map_err(|e| super::body_error(&state, e))?;
    let req: RenderRequest = serde_json::from_slice(&body)
        .map_err(|e| ApiError::BadRequest(format!("invalid render request: {e}")))?;
    let entry = state.scenes.get_for(&req.scene, &caller).ok_or_else(|| {
        ApiError::Unprocessable(format!("no scene with id {:?}: see GET /v1/scenes", req.scene))
    })?;
    let settings = req.settings(&state.config.limits, &entry.scene)?;
    super::prune(&state).await;
    let store = state.workers.store.clone();
    // The request is kept with the render's record (its mesh can be drawn after a restart).
    let request = if store.is_persistent() { serde_json::from_slice(&body).ok() } else { None };
    let job = Arc::new(Job::new(state.jobs.fresh_id(), caller.owner(), entry.clone(), settings, request));
    state.scenes.with_scene(&entry, || state.jobs.insert(job.clone())).ok_or_else(|| {
        ApiError::Unprocessable(format!("no scene with id {:?}: it was just deleted", req.scene))
    })?;
    if store.is_persistent() {
        // Written before the job can run, so that its terminal record is the last word.
        let queued = job.clone();
        let saved = tokio::task::spawn_blocking(move || save_render(&store, &queued, &queued.view(), None))
            .await
            .map_err(|e| e.to_string())
            .and_then(|r| r);
        if let Err(e) = saved {
            state.jobs.remove(&job.id);
            tracing::error!(render = %job.id, "cannot keep the render's record: {e}");
            return Err(ApiError::Unavailable(
                "the render cannot be kept on the service's disk (--data-dir): retry later".into(),
            ));
        }
    }
    if let Err(refused) = state.queue.push(job.clone()) {
        state.jobs.remove(&job.id);
        state.workers.store.delete(RecordKind::Render, &job.id);
        state.metrics.rejected.fetch_add(1, Ordering::Relaxed);
        return Err(match refused {
            Refused::Full(len) => ApiError::QueueFull(len),
            Refused::Closed => shutting_down(),
        });
    }
    let location = format!("/v1/renders/{}", job.id);
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], Json(job.view())).into_response())
}

fn shutting_down() -> ApiError {
    ApiError::Unavailable("the service is shutting down: no new renders are accepted".into())
}

/// The job `id` if `caller` may see it: another key's job is as absent as an unknown one.
fn find(state: &AppState, caller: &Caller, id: &str) -> Result<Arc<Job>, ApiError> {
    state
        .jobs
        .get(id)
        .filter(|j| caller.sees(j.owner.as_ref()))
        .ok_or_else(|| ApiError::NotFound(format!("no render with id {id:?} (finished renders expire)")))
}

/// `GET /v1/renders`: the status of every known job the caller may see.
pub async fn list(State(state): State<AppState>, caller: Caller) -> Json<serde_json::Value> {
    let mut views: Vec<JobView> =
        state.jobs.all().iter().filter(|j| caller.sees(j.owner.as_ref())).map(|j| j.view()).collect();
    views.sort_by(|a, b| a.id.cmp(&b.id));
    Json(serde_json::json!({ "renders": views }))
}

/// `GET /v1/renders/{id}`.
pub async fn get(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    Ok(Json(find(&state, &caller, &id)?.view()))
}

/// `POST /v1/renders/{id}/cancel`, and `DELETE /v1/renders/{id}` (DESIGN.md: it cancels too):
/// cancel a queued or running job, keeping its record readable until it expires (a finished
/// job is left as it is); answers the status.
pub async fn cancel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    let job = find(&state, &caller, &id)?;
    job.request_cancel("cancelled by the client");
    if state.queue.remove(&id) {
        // Taken off the queue, the job is ours to settle; its record is written first.
        let (queued, store) = (job.clone(), state.workers.store.clone());
        tokio::task::spawn_blocking(move || {
            settle(&queued, &store, Status::Cancelled, None, Some(queued.cancel_reason()), None)
        })
        .await
        .map_err(|e| ApiError::Internal(format!("cancel task: {e}")))?;
    }
    Ok(Json(job.view()))
}

/// Which encoded image.
#[derive(Clone, Copy)]
enum Kind {
    Png,
    Exr,
    Mesh,
}

async fn image(
    state: AppState,
    caller: Caller,
    id: String,
    headers: HeaderMap,
    kind: Kind,
) -> Result<Response, ApiError> {
    let job = find(&state, &caller, &id)?;
    let Some(out) = job.output.get() else {
        let v = job.view();
        return Err(ApiError::Conflict(format!("render {id:?} is {}: no image yet", v.status.name())));
    };
    let (ctype, tag) = match kind {
        Kind::Png => ("image/png", "png"),
        Kind::Exr => ("image/x-exr", "exr"),
        Kind::Mesh => ("image/png", "mesh"),
    };
    let etag = format!("\"{id}-{tag}\"");
    let cache = HeaderValue::from_static("private, max-age=3600, immutable");
    let etag_value = HeaderValue::from_str(&etag).map_err(|e| ApiError::Internal(e.to_string()))?;
    let matches = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag || t.trim() == "*"));
    if matches {
        return Ok((StatusCode::NOT_MODIFIED, [(header::ETAG, etag_value), (header::CACHE_CONTROL, cache)])
            .into_response());
    }
    let bytes = match kind {
        Kind::Png => out.png.clone(),
        Kind::Exr => out.exr.clone(),
        Kind::Mesh => {
            super::mesh::picture(job.clone(), state.workers.clone(), state.mesh_permits.clone()).await?
        }
    };
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(ctype)),
            (header::ETAG, etag_value),
            (header::CACHE_CONTROL, cache),
        ],
        bytes,
    )
        .into_response())
}

/// `GET /v1/renders/{id}/image.png`.
pub async fn png(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    h: HeaderMap,
) -> Result<Response, ApiError> {
    image(s, caller, id, h, Kind::Png).await
}

/// `GET /v1/renders/{id}/image.exr`.
pub async fn exr(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    h: HeaderMap,
) -> Result<Response, ApiError> {
    image(s, caller, id, h, Kind::Exr).await
}

/// `GET /v1/renders/{id}/mesh.png`.
pub async fn mesh(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    h: HeaderMap,
) -> Result<Response, ApiError> {
    image(s, caller, id, h, Kind::Mesh).await
}

/// `GET /v1/renders/{id}/events`: the status as server-sent `status` events, one per change,
/// ending after the terminal state.
pub async fn events(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let rx = find(&state, &caller, &id)?.subscribe();
    let stream = futures_util::stream::unfold((rx, true, false), |(mut rx, first, done)| async move {
        if done {
            return None;
        }
        if !first && rx.changed().await.is_err() {
            return None;
        }
        let view = rx.borrow_and_update().clone();
        let terminal = view.status.is_terminal();
        let event =
            Event::default().event("status").json_data(&view).unwrap_or_else(|_| Event::default().data("{}"));
        Some((Ok::<_, Infallible>(event), (rx, false, terminal)))
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()).into_response())
}
