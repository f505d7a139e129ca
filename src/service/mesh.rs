//! The mesh picture of a finished render (`GET /v1/renders/{id}/mesh.png`), drawn on its first
//! request and kept with the job's other images.
//!
//! A job keeps only the keys of the hierarchy and the view its image was made from. While both
//! are still cached, drawing the mesh costs one ray per pixel. When the hierarchy was evicted,
//! it is solved again under the same parameters and the eye triples are refined again: that
//! costs about what the job did, and under other light the re-solved mesh may differ a little
//! from the one the image was made with (refinement is radiance weighted). A render restored
//! from disk is drawn so too, while its scene is still there; the picture is kept in its record.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;
use std::time::Instant;

use axum::body::Bytes;

use super::job::{Job, JobOutput, Source};
use super::records::{save_render, Images};
use super::workers::{cache_key, time_limit_message, WorkerContext};
use super::ApiError;
use crate::pipeline::{mesh_picture, solve_for_render, RenderError};
use crate::render::Image;
use crate::rgb::Rgb;
use crate::solver::{Progress, SolveError};

/// Cancellation by deadline only: a mesh picture is bounded by the time limit of a job.
struct Deadline(Instant);

impl Progress for Deadline {
    fn cancelled(&self) -> bool {
        Instant::now() >= self.0
    }
}

/// The encoded mesh picture of `job` (which must be done), drawn once; concurrent first
/// requests wait for the one drawing. At most `permits` pictures are drawn at a time.
pub async fn picture(
    job: Arc<Job>,
    ctx: Arc<WorkerContext>,
    permits: Arc<tokio::sync::Semaphore>,
) -> Result<Bytes, ApiError> {
    let Some(out) = job.output.get() else {
        return Err(ApiError::Conflict(format!("render {:?} has no image yet", job.id)));
    };
    if out.mesh_png.get().is_none() && job.source.is_none() {
        return Err(ApiError::Conflict(format!(
            "render {:?} was restored after a restart without its scene (deleted since): its mesh \
             picture cannot be drawn",
            job.id
        )));
    }
    let bytes = out
        .mesh_png
        .get_or_try_init(|| async {
            let _permit = permits
                .acquire_owned()
                .await
                .map_err(|e| ApiError::Internal(format!("mesh permits: {e}")))?;
            let job = job.clone();
            let timeout = ctx.job_timeout;
            let metrics = ctx.metrics.clone();
            let drawn = tokio::task::spawn_blocking(move || {
                catch_unwind(AssertUnwindSafe(|| {
                    let png = draw(&job, &ctx).map(Bytes::from)?;
                    keep(&job, &ctx, &png);
                    Ok(png)
                }))
            })
            .await
            .map_err(|e| ApiError::Internal(format!("mesh task: {e}")))?;
            match drawn {
                Ok(Ok(png)) => {
                    metrics.mesh_pictures.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    Ok(png)
                }
                Ok(Err(RenderError::Solve(SolveError::Cancelled))) => {
                    Err(ApiError::Unavailable(format!("the mesh picture: {}", time_limit_message(timeout))))
                }
                Ok(Err(e)) => Err(ApiError::Internal(format!("mesh picture: {e}"))),
                Err(_) => Err(ApiError::Internal("mesh picture: the drawing panicked".into())),
            }
        })
        .await?;
    Ok(bytes.clone())
}

/// Keep the drawn picture in the job's record (a failure is logged: the picture is still
/// served, and drawn again after a restart).
fn keep(job: &Job, ctx: &WorkerContext, png: &Bytes) {
    let Some(out) = job.output.get() else { return };
    let images = Images { png: out.png.clone(), exr: out.exr.clone(), mesh: Some(png.clone()) };
    if let Err(e) = save_render(&ctx.store, job, &job.view(), Some(&images)) {
        tracing::warn!(render = %job.id, "the mesh picture is not kept: {e}");
    }
}

/// Find (or re-make) the hierarchy and view of the job's image and draw the mesh over it.
fn draw(job: &Job, ctx: &WorkerContext) -> Result<Vec<u8>, RenderError> {
    let out: &JobOutput = job.output.get().ok_or_else(|| RenderError::Invalid("no image".into()))?;
    let Source { scene: entry, settings } =
        job.source.as_ref().ok_or_else(|| RenderError::Invalid("the render has no scene".into()))?;
    let progress = Deadline(Instant::now() + ctx.job_timeout);
    let mut scene = entry.scene.clone();
    crate::pipeline::apply_lights(&mut scene, settings);
    let tracer = entry.tracer();
    let params = &settings.params;
    // A restored render's hierarchy and view are no longer cached: solve again, view afresh.
    let (key, view_key, camera) = match &out.made_from {
        Some(m) => (m.key.clone(), Some(&m.view_key), m.camera.clone()),
        None => {
            let camera = settings.eye(&scene).0.clone();
            (cache_key(entry, &scene, settings), None, camera)
        }
    };
    let emission: Vec<Rgb> = scene.polygons.iter().map(|p| p.emission).collect();
    let cached = ctx
        .cache
        .get_or_solve(key, || Ok((solve_for_render(&scene, tracer, settings, &progress)?, emission)))
        .map_err(|e| (*e).clone())?;
    let kept = view_key.filter(|k| cached.generation == k.generation()).and_then(|k| ctx.cache.view(k));
    let image = decode_exr(&out.exr)?;
    let mesh =
        mesh_picture(&scene, tracer, (&cached.solved, kept.as_deref()), &camera, params, &image, &progress)?;
    mesh.png_bytes().map_err(|e| RenderError::Invalid(format!("image encoding failed: {e}")))
}

/// The job's linear image back from its EXR (lossless: float32 both ways).
fn decode_exr(exr: &[u8]) -> Result<Image, RenderError> {
    let img = image::load_from_memory_with_format(exr, image::ImageFormat::OpenExr)
        .map_err(|e| RenderError::Invalid(format!("cannot decode the kept image: {e}")))?
        .to_rgb32f();
    let pixels = img.pixels().map(|p| Rgb::new(p[0], p[1], p[2])).collect();
    Ok(Image { width: img.width(), height: img.height(), pixels })
}
