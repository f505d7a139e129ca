//! The `/v1/scenes` routes: upload, list, describe, delete.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use sha2::{Digest, Sha256};

use super::auth::Caller;
use super::records::save_scene;
use super::scenes::{not_found, SceneEntry, SceneInfo};
use super::store::{Kind, StoreError};
use super::{ApiError, AppState};
use crate::scene::load_slice;

/// The query of `POST /v1/scenes`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UploadQuery {
    /// The id to register the scene under.
    name: Option<String>,
}

/// Longest scene name.
const MAX_NAME: usize = 64;

/// `name` if it can be a scene id: letters, digits, `.`, `_` and `-`, not starting with `.`.
fn check_name(name: &str) -> Result<&str, ApiError> {
    let ok = (1..=MAX_NAME).contains(&name.len())
        && !name.starts_with('.')
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok {
        Ok(name)
    } else {
        Err(ApiError::BadRequest(format!(
            "scene name {:?} is not valid: 1 to {MAX_NAME} letters, digits, '.', '_' or '-', not starting with '.'",
            name.chars().take(MAX_NAME + 1).collect::<String>()
        )))
    }
}

/// `POST /v1/scenes[?name=NAME]`: import a glTF (JSON or binary) body. The same bytes uploaded
/// again by the same caller are the same scene (`200` with it).
pub async fn upload(
    State(state): State<AppState>,
    caller: Caller,
    headers: HeaderMap,
    query: Result<Query<UploadQuery>, QueryRejection>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let Query(query) =
        query.map_err(|e| ApiError::BadRequest(format!("invalid query: {}", e.body_text())))?;
    let name = query.name.as_deref().map(check_name).transpose()?;
    let ctype = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let mime = ctype.split(';').next().unwrap_or("").trim().to_ascii_lowercase();
    if !matches!(
        mime.as_str(),
        "" | "model/gltf+json" | "application/json" | "model/gltf-binary" | "application/octet-stream"
    ) {
        return Err(ApiError::UnsupportedMediaType(format!(
            "content type {ctype:?} is not a glTF scene: use model/gltf+json, application/json, \
             model/gltf-binary or application/octet-stream"
        )));
    }
    let body = body.map_err(|e| super::body_error(&state, e))?;
    if body.is_empty() {
        return Err(ApiError::BadRequest("empty body: expected a glTF 2.0 file".into()));
    }
    let hash: [u8; 32] = Sha256::digest(&body).into();
    if let Some(entry) = state.scenes.same_upload(&hash, name, &caller) {
        let location = format!("/v1/scenes/{}", entry.id);
        return Ok((StatusCode::OK, [(header::LOCATION, location)], Json(entry.info())).into_response());
    }
    if let Some(n) = name {
        if state.scenes.get(n).is_some() {
            return Err(ApiError::Conflict(format!(
                "a scene named {n:?} exists with other content: choose another name or delete it first"
            )));
        }
    }
    let file = body.clone();
    let imported = tokio::task::spawn_blocking(move || catch_unwind(AssertUnwindSafe(|| load_slice(&file))))
        .await
        .map_err(|e| ApiError::Internal(format!("import task: {e}")))?;
    let scene = match imported {
        Ok(Ok(scene)) => scene,
        Ok(Err(e)) => return Err(ApiError::BadRequest(format!("glTF import failed: {e}"))),
        Err(_) => return Err(ApiError::BadRequest("glTF import failed: the file is malformed".into())),
    };
    let limit = state.config.limits.scene_patches;
    if scene.polygons.len() > limit {
        return Err(ApiError::PayloadTooLarge(format!(
            "the scene has {} input patches, over the limit of {limit} (--max-scene-patches, TRIRAD_MAX_SCENE_PATCHES)",
            scene.polygons.len()
        )));
    }
    let id = name.map_or_else(|| state.scenes.fresh_id(), str::to_string);
    let entry = Arc::new(SceneEntry::uploaded(id, scene, caller.owner(), &body));
    let store = state.workers.store.clone();
    if store.is_persistent() {
        let (id, owner) = (entry.id.clone(), entry.owner.clone());
        let saved = tokio::task::spawn_blocking(move || save_scene(&store, &id, owner, &body))
            .await
            .map_err(StoreError::from)
            .and_then(|r| r);
        if let Err(e) = saved {
            tracing::error!(scene = %entry.id, "cannot keep the scene: {e}");
            return Err(ApiError::Unavailable(
                "the scene cannot be kept on the service's disk (--data-dir): retry later".into(),
            ));
        }
    }
    if !state.scenes.insert_new(entry.clone()) {
        return Err(ApiError::Conflict(format!(
            "a scene named {:?} was uploaded meanwhile: choose another name",
            entry.id
        )));
    }
    let location = format!("/v1/scenes/{}", entry.id);
    Ok((StatusCode::CREATED, [(header::LOCATION, location)], Json(entry.info())).into_response())
}

/// `GET /v1/scenes`: the scenes the caller may see.
pub async fn list(State(state): State<AppState>, caller: Caller) -> Json<serde_json::Value> {
    let scenes: Vec<_> = state
        .scenes
        .listing(&caller)
        .into_iter()
        .map(|(id, sample, n)| serde_json::json!({"id": id, "sample": sample, "input_patches": n}))
        .collect();
    Json(serde_json::json!({ "scenes": scenes }))
}

/// `GET /v1/scenes/{id}`.
pub async fn get(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<SceneInfo>, ApiError> {
    let entry = state.scenes.get_for(&id, &caller).ok_or_else(|| not_found(&id))?;
    Ok(Json(entry.info()))
}

/// `DELETE /v1/scenes/{id}`: sample scenes are read-only (`403`); finished renders keep their
/// copy. A scene a queued or running render uses is refused with `409` naming the renders.
pub async fn delete(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    state.scenes.remove_unused(&id, |id| state.jobs.using_scene(id), &caller)?;
    let store = state.workers.store.clone();
    if store.is_persistent() {
        tokio::task::spawn_blocking(move || store.delete(Kind::Scene, &id))
            .await
            .map_err(|e| ApiError::Internal(format!("scene deletion task: {e}")))?;
    }
    Ok(StatusCode::NO_CONTENT)
}
