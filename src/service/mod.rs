//! The HTTP render service (`docs/CONTRACTS.md`, "HTTP contract"): scenes, render jobs on worker
//! threads, a byte-bounded hierarchy cache, Prometheus metrics and problem+json errors.
//!
//! [`app`] builds the router over an [`AppState`] so tests can drive it; [`run`] serves it on a
//! listener; [`serve`] is the CLI's entry point.

mod auth;
mod cache;
mod config;
mod error;
mod job;
mod jobs;
mod mesh;
mod metrics;
mod progress;
mod queue;
mod records;
mod renders;
mod request;
mod scene_routes;
mod scenes;
mod store;
mod viewer;
mod workers;

use std::future::Future;
use std::io::IsTerminal;
use std::ops::Deref;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use tower_http::limit::RequestBodyLimitLayer;

pub use auth::ApiKeys;
pub use config::{default_memory_mb, default_workers, Config, Limits, MAX_IMAGE_SIDE};
pub use error::{ApiError, PROBLEM_JSON};
pub use job::{JobView, Status};

use cache::HierarchyCache;
use jobs::Jobs;
use metrics::{Gauges, Metrics};
use queue::Queue;
use scenes::Scenes;
use store::{Kind, Store};
use workers::{settle, WorkerContext};

/// The OpenAPI description served at `GET /openapi.yaml`.
pub const OPENAPI_YAML: &str = include_str!("../../openapi.yaml");

/// Everything the handlers share.
pub struct Shared {
    /// The configuration.
    pub config: Config,
    scenes: Scenes,
    jobs: Jobs,
    queue: Arc<Queue>,
    cache: Arc<HierarchyCache>,
    metrics: Arc<Metrics>,
    workers: Arc<WorkerContext>,
    /// Mesh pictures drawn at once (as many as workers).
    mesh_permits: Arc<tokio::sync::Semaphore>,
    /// Set on SIGTERM: new renders are refused with `503`.
    draining: AtomicBool,
}

/// The handlers' state: cheap to clone.
#[derive(Clone)]
pub struct AppState(Arc<Shared>);

impl Deref for AppState {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

impl AppState {
    /// Register the sample scenes and start the worker threads.
    pub fn new(mut config: Config) -> Result<AppState, String> {
        if config.workers == 0 || config.workers > 1024 {
            return Err(format!("workers must be in 1..=1024, got {}", config.workers));
        }
        config.limits.validate()?;
        let per_job = config.job_memory_mb()?;
        if let Some(keys) = &config.api_keys {
            tracing::info!(keys = keys.len(), "API keys required on every route but /healthz");
        }
        tracing::info!(
            service_mb = config.limits.max_memory_mb,
            per_render_mb = per_job,
            cache_mb = config.cache_mb,
            workers = config.workers,
            "memory budget"
        );
        config.limits.max_job_memory_mb = per_job;
        crate::memory::set_process_budget(Some(config.limits.max_memory_mb.saturating_mul(1_000_000)));
        let store = Arc::new(match &config.data_dir {
            Some(dir) => Store::open(dir).map_err(|e| e.to_string())?,
            None => Store::memory(),
        });
        let l = &config.limits;
        let scenes = Scenes::with_samples();
        let jobs = Jobs::new(l.finished_ttl, l.max_finished, l.finished_bytes);
        if store.is_persistent() {
            scenes.continue_after(records::highest_id(&store, Kind::Scene, "scene-"));
            jobs.continue_after(records::highest_id(&store, Kind::Render, "r"));
            let kept_scenes = records::restore_scenes(&store);
            let kept_scenes = kept_scenes.into_iter().map(|e| scenes.insert(e)).count();
            let kept_renders = records::restore_renders(&store, &scenes, l);
            let kept_renders = kept_renders.into_iter().map(|j| jobs.insert(j)).count();
            for id in jobs.prune() {
                store.delete(Kind::Render, &id);
            }
            tracing::info!(scenes = kept_scenes, renders = kept_renders, "restored from the data folder");
        }
        let metrics = Arc::new(Metrics::default());
        let cache = Arc::new(HierarchyCache::new(config.cache_mb.saturating_mul(1 << 20), metrics.clone()));
        let queue = Arc::new(Queue::new(config.limits.max_queue));
        let workers = Arc::new(WorkerContext {
            queue: queue.clone(),
            cache: cache.clone(),
            metrics: metrics.clone(),
            job_timeout: config.limits.job_timeout,
            store,
        });
        workers::spawn_workers(config.workers, workers.clone())?;
        let mesh_permits = Arc::new(tokio::sync::Semaphore::new(config.workers));
        Ok(AppState(Arc::new(Shared {
            scenes,
            jobs,
            queue,
            cache,
            metrics,
            workers,
            mesh_permits,
            draining: AtomicBool::new(false),
            config,
        })))
    }
}

/// The router with every route of `openapi.yaml`.
pub fn app(state: AppState) -> Router {
    let limit = state.config.limits.body_bytes;
    Router::new()
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .route("/openapi.yaml", get(openapi))
        .route("/v1/scenes", get(scene_routes::list).post(scene_routes::upload))
        .route("/v1/scenes/{id}", get(scene_routes::get).delete(scene_routes::delete))
        .route("/v1/renders", get(renders::list).post(renders::create))
        .route("/v1/renders/{id}", get(renders::get).delete(renders::delete))
        .route("/v1/renders/{id}/cancel", post(renders::cancel))
        .route("/v1/renders/{id}/image.png", get(renders::png))
        .route("/v1/renders/{id}/image.exr", get(renders::exr))
        .route("/v1/renders/{id}/mesh.png", get(renders::mesh))
        .route("/v1/renders/{id}/events", get(renders::events))
        .merge(viewer::routes())
        .fallback(fallback)
        .layer(DefaultBodyLimit::max(limit))
        .layer(RequestBodyLimitLayer::new(limit))
        .layer(axum::middleware::map_response_with_state(state.clone(), problemize))
        .layer(axum::middleware::from_fn_with_state(state.clone(), auth::authenticate))
        .layer(axum::middleware::from_fn(log_request))
        .with_state(state)
}

/// One log line per request: method, path, status, milliseconds and the key's id (never the
/// key). Health checks and scrapes log at debug level: they come every few seconds.
async fn log_request(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let (method, path) = (req.method().clone(), req.uri().path().to_owned());
    let t0 = std::time::Instant::now();
    let response = next.run(req).await;
    let ms = format!("{:.1}", t0.elapsed().as_secs_f64() * 1e3);
    let key = response.extensions().get::<auth::Caller>().and_then(|c| c.0.as_ref()).map(auth::Owner::id);
    let (status, key) = (response.status().as_u16(), key.unwrap_or("-"));
    if matches!(path.as_str(), "/healthz" | "/metrics") {
        tracing::debug!(target: "trirad::http", %method, path, status, ms, key, "request");
    } else {
        tracing::info!(target: "trirad::http", %method, path, status, ms, key, "request");
    }
    response
}

/// Serve on `listener` until `shutdown` completes, then shut down gracefully ([`drain`]);
/// also expires finished jobs periodically.
pub async fn run(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), String> {
    let pruner = state.clone();
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs(30));
        loop {
            tick.tick().await;
            prune(&pruner).await;
        }
    });
    let (drained_tx, drained_rx) = tokio::sync::oneshot::channel::<()>();
    let draining = state.clone();
    // The server keeps answering while jobs drain (clients can poll them to their end), then
    // stops accepting and lets open requests (event streams) finish.
    let stop = async move {
        shutdown.await;
        drain(&draining).await;
        let _ = drained_tx.send(());
    };
    let server = axum::serve(listener, app(state)).with_graceful_shutdown(stop);
    // A connection that will not close must not hold the process past the drain.
    let deadline = async {
        if drained_rx.await.is_ok() {
            tokio::time::sleep(Duration::from_secs(2)).await;
        } else {
            std::future::pending::<()>().await;
        }
    };
    tokio::select! {
        r = server => r.map_err(|e| format!("server: {e}")),
        _ = deadline => {
            tracing::warn!("connections still open 2 s after the drain: closing them");
            Ok(())
        }
    }
}

/// The graceful shutdown: refuse new renders (`503`), cancel the queued jobs, give the running
/// ones `shutdown_grace` to finish, then cancel them too and wait (up to 5 s) until they stop.
pub async fn drain(state: &AppState) {
    state.draining.store(true, Ordering::SeqCst);
    let queued = state.queue.close();
    let (cancel, store) = (queued.clone(), state.workers.store.clone());
    let settled = tokio::task::spawn_blocking(move || {
        for job in &cancel {
            job.request_cancel("cancelled: the service is shutting down");
            settle(job, &store, Status::Cancelled, None, Some(job.cancel_reason()), None);
        }
    });
    if let Err(e) = settled.await {
        tracing::error!("cancelling the queued jobs: {e}");
    }
    let running = state.jobs.unfinished().len();
    tracing::info!(queued = queued.len(), running, "shutting down: queued jobs cancelled");
    let grace_end = Instant::now() + state.config.shutdown_grace;
    let mut cancelled = 0;
    loop {
        let running = state.jobs.unfinished();
        if running.is_empty() {
            break;
        }
        if Instant::now() >= grace_end {
            if cancelled == 0 {
                for job in &running {
                    job.request_cancel(&format!(
                        "cancelled: the service is shutting down and the job did not finish within the {} s grace (--shutdown-grace-s)",
                        state.config.shutdown_grace.as_secs_f64()
                    ));
                }
                cancelled = running.len();
                tracing::info!(cancelled, "shutting down: running jobs past the grace cancelled");
            } else if Instant::now() >= grace_end + Duration::from_secs(5) {
                tracing::warn!(still_running = running.len(), "shutting down with jobs still running");
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tracing::info!("shut down: no job left running");
}

/// Forget finished jobs past their time or beyond the bounds, and delete their records.
async fn prune(state: &AppState) {
    let dropped = state.jobs.prune();
    if dropped.is_empty() || !state.workers.store.is_persistent() {
        return;
    }
    let store = state.workers.store.clone();
    let deleted = tokio::task::spawn_blocking(move || {
        for id in &dropped {
            store.delete(Kind::Render, id);
        }
    });
    if let Err(e) = deleted.await {
        tracing::error!("deleting expired render records: {e}");
    }
}

/// Start the service on `config.addr` and serve until Ctrl-C or SIGTERM.
pub fn serve(config: Config) -> Result<(), String> {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| "info,tower_http=warn".into());
    let log = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    let _ = if config.log_json { log.json().try_init() } else { log.with_ansi(colour).try_init() };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the async runtime: {e}"))?;
    let addr = config.addr.clone();
    let state = AppState::new(config)?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&addr)
            .await
            .map_err(|e| format!("cannot listen on {addr}: {e}"))?;
        tracing::info!("trirad listening on http://{}", listener.local_addr().map_err(|e| e.to_string())?);
        run(listener, state, shutdown_signal()).await
    })
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
    tracing::info!("signal received: shutting down");
}

/// A body extraction failure as a problem: too large, or unreadable.
fn body_error(state: &AppState, e: BytesRejection) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::PayloadTooLarge(format!(
            "request body larger than the limit of {} bytes (--max-body-mb, TRIRAD_MAX_BODY_MB)",
            state.config.limits.body_bytes
        ))
    } else {
        ApiError::BadRequest(format!("cannot read the request body: {e}"))
    }
}

/// Turn any error response not already a problem (the body-limit layer's 413, axum's 405) into
/// one, keeping its status and headers such as `Allow`.
///
/// A `413` also says `Connection: close`: its body was not read, so the connection cannot carry
/// another request, and a client that pooled it would see its next request fail.
async fn problemize(State(state): State<AppState>, mut resp: Response) -> Response {
    let status = resp.status();
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        resp.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
    }
    let is_problem =
        resp.headers().get(header::CONTENT_TYPE).is_some_and(|v| v.as_bytes() == PROBLEM_JSON.as_bytes());
    if !(status.is_client_error() || status.is_server_error()) || is_problem {
        return resp;
    }
    let detail = match status {
        StatusCode::PAYLOAD_TOO_LARGE => {
            format!(
                "request body larger than the limit of {} bytes (--max-body-mb, TRIRAD_MAX_BODY_MB)",
                state.config.limits.body_bytes
            )
        }
        StatusCode::METHOD_NOT_ALLOWED => "method not allowed on this resource".to_string(),
        StatusCode::NOT_FOUND => "no such resource".to_string(),
        s => s.canonical_reason().unwrap_or("error").to_string(),
    };
    let (mut parts, _) = resp.into_parts();
    let fresh = error::problem(status, &detail);
    parts.headers.remove(header::CONTENT_LENGTH);
    parts.headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    let (_, body) = fresh.into_parts();
    Response::from_parts(parts, body)
}

async fn fallback() -> ApiError {
    ApiError::NotFound("no such route: see GET /openapi.yaml".into())
}

async fn healthz() -> impl IntoResponse {
    axum::Json(serde_json::json!({ "status": "ok" }))
}

async fn metrics(State(state): State<AppState>) -> Response {
    let gauges = Gauges {
        jobs: state.jobs.counts(),
        queue_length: state.queue.waiting(),
        cache_bytes: state.cache.bytes(),
        cache_entries: state.cache.entries(),
        scenes: state.scenes.count(),
        finished_bytes: state.jobs.finished_bytes(),
    };
    let text = state.metrics.render(&gauges);
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text).into_response()
}

async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/yaml")], OPENAPI_YAML).into_response()
}
