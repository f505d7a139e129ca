//! The `/v1/renders` routes: submit, poll, fetch images, cancel, follow events.

use std::convert::Infallible;
use std::sync::atomic::Ordering;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;

use super::auth::Caller;
use super::job::{Job, JobView, Status};
use super::queue::Refused;
use super::records::{id_number, save_render};
use super::request::RenderRequest;
use super::store::Kind as RecordKind;
use super::store::StoreError;
use super::workers::settle;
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
    let json_limit = state.config.limits.json_body_bytes;
    let declared = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > json_limit as u64) {
        return Err(json_too_large(json_limit));
    }
    let body = body.map_err(|e| super::body_error(&state, e))?;
    if body.len() > json_limit {
        return Err(json_too_large(json_limit));
    }
    let value: serde_json::Value = serde_json::from_slice(&body)
        .map_err(|e| ApiError::BadRequest(format!("invalid render request: not JSON: {e}")))?;
    if !value.is_object() {
        return Err(ApiError::BadRequest(
            "invalid render request: expected a JSON object such as {\"scene\": \"cornell\"}".into(),
        ));
    }
    let req = RenderRequest::deserialize(&value)
        .map_err(|e| ApiError::BadRequest(format!("invalid render request: {e}")))?;
    let entry = state.scenes.get_for(&req.scene, &caller).ok_or_else(|| {
        ApiError::Unprocessable(format!("no scene with id {:?}: see GET /v1/scenes", req.scene))
    })?;
    req.check_lights(&entry.id, entry.light_names())?;
    let settings = req.settings(&state.config.limits, &entry.scene)?;
    super::prune(&state).await;
    let store = state.workers.store.clone();
    // Kept in the status and the record (a mesh can be drawn after a restart): validated, so
    // bounded by the JSON limit and the scene's names.
    let request = Some(value);
    let job = Arc::new(Job::new(state.jobs.fresh_id(), caller.owner(), entry.clone(), settings, request));
    state.scenes.with_scene(&entry, || state.jobs.insert(job.clone())).ok_or_else(|| {
        ApiError::Unprocessable(format!("no scene with id {:?}: it was just deleted", req.scene))
    })?;
    if store.is_persistent() {
        // Written before the job can run, so that its terminal record is the last word.
        let queued = job.clone();
        let saved = tokio::task::spawn_blocking(move || save_render(&store, &queued, &queued.view(), None))
            .await
            .map_err(StoreError::from)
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

fn json_too_large(limit: usize) -> ApiError {
    ApiError::PayloadTooLarge(format!(
        "render request larger than the limit of {limit} bytes for JSON bodies (--max-json-kb, TRIRAD_MAX_JSON_KB)"
    ))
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

/// The query of `GET /v1/renders`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    /// Most renders to list.
    limit: Option<usize>,
    /// The `next` of the page before: list renders older than it.
    cursor: Option<String>,
    /// Only renders in this state.
    status: Option<Status>,
    /// Only renders of this scene.
    scene: Option<String>,
}

/// Most renders one page lists.
const MAX_PAGE: usize = 1000;

/// `GET /v1/renders[?limit=N&cursor=C&status=S&scene=ID]`: the renders the caller may see,
/// newest first, with `next` (a cursor) when there are more.
pub async fn list(
    State(state): State<AppState>,
    caller: Caller,
    query: Result<Query<ListQuery>, QueryRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::BadRequest(format!("invalid query: {}", e.body_text())))?;
    let limit = q.limit.unwrap_or(100);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::BadRequest(format!("limit must be from 1 to {MAX_PAGE}, got {limit}")));
    }
    let before = match &q.cursor {
        None => u64::MAX,
        Some(c) => id_number(c, "r")
            .ok_or_else(|| ApiError::BadRequest(format!("cursor {:?} is not one this service gave", c)))?,
    };
    let mut views: Vec<(u64, JobView)> = state
        .jobs
        .all()
        .iter()
        .filter(|j| caller.sees(j.owner.as_ref()))
        .filter_map(|j| Some((id_number(&j.id, "r")?, j.view())))
        .filter(|(n, v)| {
            *n < before
                && q.status.is_none_or(|s| s == v.status)
                && q.scene.as_ref().is_none_or(|s| *s == v.scene)
        })
        .collect();
    views.sort_by_key(|v| std::cmp::Reverse(v.0));
    let next = (views.len() > limit).then(|| views[limit - 1].1.id.clone());
    views.truncate(limit);
    let renders: Vec<JobView> = views.into_iter().map(|(_, v)| v).collect();
    Ok(Json(serde_json::json!({ "renders": renders, "next": next })))
}

/// `GET /v1/renders/{id}`.
pub async fn get(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    Ok(Json(find(&state, &caller, &id)?.view()))
}

/// `POST /v1/renders/{id}/cancel`: cancel a queued or running job, keeping its record (a
/// finished job is left as it is); answers `202` with the status.
pub async fn cancel(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = find(&state, &caller, &id)?;
    stop(&state, &job, "cancelled by the client").await?;
    Ok((StatusCode::ACCEPTED, Json(job.view())).into_response())
}

/// `DELETE /v1/renders/{id}`: cancel the job if it still runs and remove it, its record and its
/// images: `204`, and `404` from then on.
pub async fn delete(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    let job = find(&state, &caller, &id)?;
    state.jobs.remove(&id);
    let store = state.workers.store.clone();
    let deleted = job.clone();
    tokio::task::spawn_blocking(move || deleted.delete_record(&store))
        .await
        .map_err(|e| ApiError::Internal(format!("delete task: {e}")))?;
    stop(&state, &job, "the render was deleted").await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Ask `job` to stop; a queued one is taken off the queue and settled here, a running one
/// stops within a second on its worker.
async fn stop(state: &AppState, job: &Arc<Job>, reason: &str) -> Result<(), ApiError> {
    job.request_cancel(reason);
    if state.queue.remove(&job.id) {
        // Taken off the queue, the job is ours to settle; its record is written first.
        let (queued, store) = (job.clone(), state.workers.store.clone());
        tokio::task::spawn_blocking(move || {
            settle(&queued, &store, Status::Cancelled, None, Some(queued.cancel_reason()), None)
        })
        .await
        .map_err(|e| ApiError::Internal(format!("cancel task: {e}")))?;
    }
    Ok(())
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
        let why = match v.status {
            Status::Cancelled => "was cancelled: it has no image".to_string(),
            Status::Failed => {
                format!("failed: it has no image ({})", v.error.as_deref().unwrap_or("no reason given"))
            }
            s => format!("is {}: no image yet", s.name()),
        };
        return Err(ApiError::Conflict(format!("render {id:?} {why}")));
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
