//! The browser viewer: `GET /` and its static files under `/viewer/`, embedded in
//! the binary so the service needs no folder beside it, plus the one thing the viewer needs that
//! the API does not say: a scene's default camera, to orbit from.
//!
//! The files are plain HTML, CSS and JavaScript modules in `viewer/`; nothing is built. They
//! are served with `Cache-Control: no-cache` and an `ETag` of their content, so a browser
//! revalidates each load (a `304` when nothing changed) and never runs files of an older binary.

use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use glam::Vec3;
use serde::Serialize;

use super::{ApiError, AppState};
use crate::scene::Camera;

/// One embedded file.
struct Asset {
    name: &'static str,
    content_type: &'static str,
    body: &'static str,
    /// Of the content, for the `ETag`.
    hash: u64,
}

/// The page's policy: everything from this origin, images also from `data:` (the empty icon
/// that keeps browsers from asking for `/favicon.ico`) and `blob:`, no inline script or style.
const CSP: &str = "default-src 'self'; img-src 'self' data: blob:; object-src 'none'; base-uri 'none'; \
                   frame-ancestors 'none'; form-action 'none'";

/// A hash of `body` for its ETag: FNV-1a over its bytes, computed when the binary is built.
const fn etag_of(body: &str) -> u64 {
    let bytes = body.as_bytes();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
        i += 1;
    }
    h
}

/// An embedded file under `viewer/`, with its ETag.
macro_rules! asset {
    ($name:literal, $ctype:literal) => {{
        const BODY: &str = include_str!(concat!("viewer/", $name));
        Asset { name: $name, content_type: $ctype, body: BODY, hash: etag_of(BODY) }
    }};
}

const INDEX: Asset = asset!("index.html", "text/html; charset=utf-8");
/// The files `GET /viewer/{file}` serves (`openapi.yaml` lists the same names).
const FILES: [Asset; 4] = [
    asset!("app.js", "text/javascript; charset=utf-8"),
    asset!("api.js", "text/javascript; charset=utf-8"),
    asset!("orbit.js", "text/javascript; charset=utf-8"),
    asset!("style.css", "text/css; charset=utf-8"),
];

/// The viewer's routes: merged into [`super::app`].
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/", get(index))
        .route("/viewer/{file}", get(file))
        .route("/viewer/scenes/{id}/camera", get(camera))
}

/// `GET /`: the viewer's page.
async fn index(headers: HeaderMap) -> Result<Response, ApiError> {
    let mut resp = serve(&INDEX, &headers)?;
    resp.headers_mut().insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CSP));
    Ok(resp)
}

/// `GET /viewer/{file}`: a script or the style sheet.
async fn file(Path(name): Path<String>, headers: HeaderMap) -> Result<Response, ApiError> {
    let asset = FILES
        .iter()
        .find(|a| a.name == name)
        .ok_or_else(|| ApiError::NotFound(format!("no viewer file {name:?}")))?;
    serve(asset, &headers)
}

fn serve(asset: &Asset, headers: &HeaderMap) -> Result<Response, ApiError> {
    let tag = format!("\"{:016x}\"", asset.hash);
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == tag || t.trim() == "*"));
    let cache = (header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    let etag = (header::ETAG, HeaderValue::from_str(&tag).map_err(|e| ApiError::Internal(e.to_string()))?);
    if fresh {
        return Ok((StatusCode::NOT_MODIFIED, [cache, etag]).into_response());
    }
    let nosniff = (header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    let ctype = (header::CONTENT_TYPE, HeaderValue::from_static(asset.content_type));
    Ok(([ctype, cache, etag, nosniff], asset.body).into_response())
}

/// A scene's default camera as a look-at: what `camera` of a render takes, with the target on
/// the view axis at the depth of the scene's centre, the point an orbit turns around.
#[derive(Serialize)]
struct LookAt {
    position: [f64; 3],
    target: [f64; 3],
    up: [f32; 3],
    yfov_deg: f32,
}

impl LookAt {
    /// In the file's coordinates: the scene's own moved by `origin` (see `Scene::origin`).
    fn of(camera: &Camera, (lo, hi): (Vec3, Vec3), origin: glam::DVec3) -> LookAt {
        let depth = (0.5 * (lo + hi) - camera.position).dot(camera.forward);
        // A centre behind the eye (or no geometry) still needs a pivot in front of it.
        let depth = if depth.is_finite() && depth > 1e-3 * (hi - lo).length() {
            depth
        } else {
            (hi - lo).length().max(1.0)
        };
        let target = camera.position + camera.forward * depth;
        let target = if target.is_finite() && target != camera.position {
            target
        } else {
            camera.position + camera.forward
        };
        LookAt {
            position: (camera.position.as_dvec3() + origin).to_array(),
            target: (target.as_dvec3() + origin).to_array(),
            up: camera.up.to_array(),
            yfov_deg: camera.yfov.to_degrees(),
        }
    }
}

/// `GET /viewer/scenes/{id}/camera`.
/// Another key's scene answers as an unknown one.
async fn camera(
    State(state): State<AppState>,
    caller: super::auth::Caller,
    Path(id): Path<String>,
) -> Result<Json<LookAt>, ApiError> {
    let entry = state
        .scenes
        .get_for(&id, &caller)
        .ok_or_else(|| ApiError::NotFound(format!("no scene with id {id:?}")))?;
    Ok(Json(LookAt::of(&entry.scene.camera, entry.scene.bounds(), entry.scene.origin)))
}
