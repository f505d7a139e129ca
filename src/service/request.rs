//! The body of `POST /v1/renders`, parsed and checked against `openapi.yaml`'s bounds and the
//! service's limits into the pipeline's [`RenderSettings`].
//!
//! Numbers are read as `f64` and checked against the bounds the description states before they
//! become the solver's `f32`: a value just past a bound is refused, not rounded into range.

use std::collections::{BTreeMap, BTreeSet};

use glam::DVec3;
use serde::Deserialize;

use super::{ApiError, Limits};
use crate::pipeline::{validate, RenderSettings, MAX_EXPOSURE};
use crate::rgb::Rgb;
use crate::scene::{Camera, Scene, Sky, MAX_CAMERA_COORDINATE};
use crate::solver::{ImportanceMode, Quality};

/// Largest emitted radiance component (`Rgb` in `openapi.yaml`).
const MAX_RADIANCE: f64 = 1e38;
/// Bounds of `feps` and `seps`.
const EPS_RANGE: (f64, f64) = (1e-30, 1e30);
/// Largest seed (2^53 - 1: every client's JSON numbers hold it exactly).
const MAX_SEED: u64 = (1 << 53) - 1;

/// The body of `POST /v1/renders`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderRequest {
    /// The scene id.
    pub scene: String,
    #[serde(default = "default_size", deserialize_with = "integer")]
    width: u32,
    #[serde(default = "default_size", deserialize_with = "integer")]
    height: u32,
    #[serde(default, deserialize_with = "present")]
    quality: Option<Quality>,
    #[serde(default, deserialize_with = "present")]
    solver: Option<SolverOverrides>,
    #[serde(default)]
    lights: BTreeMap<String, [f64; 3]>,
    #[serde(default, deserialize_with = "present")]
    camera: Option<CameraSpec>,
    #[serde(default, deserialize_with = "present")]
    sky: Option<SkySpec>,
    #[serde(default, deserialize_with = "present")]
    exposure: Option<f64>,
    /// `view`: refine for this render's camera (its hierarchy is cached for that camera and
    /// image shape); `off` (the default): for any camera.
    #[serde(default, deserialize_with = "present")]
    importance: Option<ImportanceMode>,
}

/// A sky: one radiance, or a zenith and a horizon radiance.
#[derive(Deserialize)]
#[serde(untagged)]
enum SkySpec {
    Uniform([f64; 3]),
    Gradient { zenith: [f64; 3], horizon: [f64; 3] },
}

fn default_size() -> u32 {
    256
}

/// Solver knobs overriding the quality preset.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SolverOverrides {
    #[serde(default, deserialize_with = "present")]
    feps: Option<f64>,
    #[serde(default, deserialize_with = "present")]
    seps: Option<f64>,
    #[serde(default, deserialize_with = "present")]
    aeps: Option<f64>,
    #[serde(default, deserialize_with = "some_integer")]
    max_iterations: Option<u32>,
    #[serde(default, deserialize_with = "some_integer")]
    visibility_rays: Option<u32>,
    #[serde(default, deserialize_with = "some_integer")]
    seed: Option<u64>,
}

/// A look-at camera.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
    position: [f64; 3],
    target: [f64; 3],
    #[serde(default, deserialize_with = "present")]
    up: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "present")]
    yfov_deg: Option<f64>,
}

/// An optional field that, when present, must hold a value: `openapi.yaml` allows no `null`
/// (serde's `Option` would take `null` as absent).
fn present<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(d).map(Some)
}

/// An integer field that also takes an integral number written as a float (`256.0`): JSON
/// Schema, and so `openapi.yaml`, counts it as an integer.
fn integer<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: TryFrom<u64>,
{
    let n = serde_json::Number::deserialize(d)?;
    let v = match (n.as_u64(), n.as_f64()) {
        (Some(v), _) => Some(v),
        (None, Some(f)) if f.fract() == 0.0 && (0.0..=u64::MAX as f64).contains(&f) => Some(f as u64),
        _ => None,
    };
    v.and_then(|v| T::try_from(v).ok())
        .ok_or_else(|| serde::de::Error::custom(format!("{n} is not an integer in range")))
}

fn some_integer<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: TryFrom<u64>,
{
    integer(d).map(Some)
}

/// `v` as a person writes it: `0`, `179.9`, `1e38`, `1e-12`.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `name` cut to a length a message can quote.
fn short(name: &str) -> String {
    const MAX: usize = 64;
    if name.chars().count() <= MAX {
        name.to_string()
    } else {
        name.chars().take(MAX).collect::<String>() + "..."
    }
}

/// `v` as `f32` when it is finite and in `lo..=hi`, else a problem naming `what`.
fn bounded(what: &str, v: f64, lo: f64, hi: f64) -> Result<f32, ApiError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v as f32)
    } else {
        Err(ApiError::BadRequest(format!("{what} must be from {} to {}, got {}", num(lo), num(hi), num(v))))
    }
}

/// Most names a `422` of unknown light names lists.
const NAMES_SHOWN: usize = 20;

impl RenderRequest {
    /// A `422` unless every name in `lights` is one of the scene's `known` names (or a sky's
    /// when the request brings a sky).
    pub fn check_lights(&self, scene: &str, known: &BTreeSet<String>) -> Result<(), ApiError> {
        let sky = self.sky.is_some();
        let sky_name = |n: &str| matches!(n, "sky" | "sky_zenith" | "sky_horizon");
        let unknown: Vec<&String> =
            self.lights.keys().filter(|n| !(known.contains(*n) || (sky && sky_name(n)))).collect();
        let Some(first) = unknown.first() else { return Ok(()) };
        let quoted = |names: &mut dyn Iterator<Item = &String>| {
            names.take(NAMES_SHOWN).map(|n| format!("{:?}", short(n))).collect::<Vec<_>>().join(", ")
        };
        let more = match unknown.len() {
            1 => String::new(),
            n => format!(" (and {} more unknown)", n - 1),
        };
        let names = if known.is_empty() {
            "it has none".to_string()
        } else {
            let extra = known.len().saturating_sub(NAMES_SHOWN);
            let tail = if extra > 0 { format!(" and {extra} more") } else { String::new() };
            format!("its names are {}{tail}", quoted(&mut known.iter()))
        };
        let hint = if unknown.iter().any(|n| sky_name(n)) {
            "; a request's \"sky\" adds \"sky\", \"sky_zenith\" and \"sky_horizon\""
        } else {
            ""
        };
        Err(ApiError::Unprocessable(format!(
            "lights: scene {scene:?} has no emitter or light named {:?}{more}; {names}{hint} (GET /v1/scenes/{scene})",
            short(first)
        )))
    }

    /// The pipeline settings, checked against the service limits and the pipeline's rules.
    /// A camera is in the file's coordinates (`scene.origin` says where the scene's lie in them).
    pub fn settings(&self, limits: &Limits, scene: &Scene) -> Result<RenderSettings, ApiError> {
        let default_camera = &scene.camera;
        let max_dim = limits.max_dimension;
        if !(1..=max_dim).contains(&self.width) || !(1..=max_dim).contains(&self.height) {
            return Err(ApiError::BadRequest(format!(
                "image size {}x{} out of range: width and height must be in 1..={max_dim}",
                self.width, self.height
            )));
        }
        let mut params = self.quality.unwrap_or(Quality::Normal).params();
        params.max_elements = limits.max_elements;
        params.max_triples = limits.max_triples;
        params.max_memory_mb = limits.max_job_memory_mb;
        if let Some(s) = &self.solver {
            let (lo, hi) = EPS_RANGE;
            if let Some(v) = s.feps {
                params.feps = bounded("solver.feps", v, lo, hi)?;
            }
            if let Some(v) = s.seps {
                params.seps = bounded("solver.seps", v, lo, hi)?;
                // The secant (grazing) bound follows seps unless the service grows a knob for it.
                params.ceps = params.seps;
            }
            if let Some(v) = s.aeps {
                params.aeps = bounded("solver.aeps", v, 1e-12, 1.0)?;
            }
            params.max_iterations = s.max_iterations.unwrap_or(params.max_iterations);
            params.visibility_rays = s.visibility_rays.unwrap_or(params.visibility_rays);
            if let Some(seed) = s.seed {
                if seed > MAX_SEED {
                    return Err(ApiError::BadRequest(format!("solver.seed must be at most {MAX_SEED}")));
                }
                params.seed = seed;
            }
        }
        if let Some(m) = self.importance {
            params.importance = m;
        }
        let mut lights = BTreeMap::new();
        for (name, c) in &self.lights {
            let mut rgb = [0.0f32; 3];
            for (out, v) in rgb.iter_mut().zip(c) {
                *out = bounded(&format!("light {name:?}: emission"), *v, 0.0, MAX_RADIANCE)?;
            }
            lights.insert(name.clone(), Rgb::new(rgb[0], rgb[1], rgb[2]));
        }
        let camera = match &self.camera {
            None => None,
            Some(c) => Some(camera(c, default_camera, scene.origin)?),
        };
        let radiance = |what: &str, c: &[f64; 3]| -> Result<Rgb, ApiError> {
            let mut rgb = [0.0f32; 3];
            for (out, v) in rgb.iter_mut().zip(c) {
                *out = bounded(what, *v, 0.0, MAX_RADIANCE)?;
            }
            Ok(Rgb::new(rgb[0], rgb[1], rgb[2]))
        };
        let sky = match &self.sky {
            None => None,
            Some(SkySpec::Uniform(c)) => Some(Sky::Uniform(radiance("sky", c)?)),
            Some(SkySpec::Gradient { zenith, horizon }) => Some(Sky::Gradient {
                zenith: radiance("sky.zenith", zenith)?,
                horizon: radiance("sky.horizon", horizon)?,
            }),
        };
        let exposure = match self.exposure {
            None => 0.0,
            Some(v) => bounded("exposure", v, -f64::from(MAX_EXPOSURE), f64::from(MAX_EXPOSURE))?,
        };
        let settings = RenderSettings {
            width: self.width,
            height: self.height,
            params,
            lights,
            camera,
            sky,
            exposure,
            mesh: false,
        };
        validate(&settings).map_err(|e| ApiError::BadRequest(e.to_string()))?;
        Ok(settings)
    }
}

/// The camera, with its degenerate cases (`422`: each number is valid, their combination is
/// not) found in `f64` (where coordinates up to the bound
/// cannot overflow) before it becomes the renderer's `f32` camera.
fn camera(c: &CameraSpec, default: &Camera, origin: DVec3) -> Result<Camera, ApiError> {
    let vec = |what: &str, v: [f64; 3]| -> Result<DVec3, ApiError> {
        for x in v {
            bounded(&format!("camera.{what} coordinates"), x, -MAX_CAMERA_COORDINATE, MAX_CAMERA_COORDINATE)?;
        }
        Ok(DVec3::from_array(v))
    };
    let position = vec("position", c.position)?;
    let target = vec("target", c.target)?;
    let up = vec("up", c.up.unwrap_or([0.0, 1.0, 0.0]))?;
    let yfov = match c.yfov_deg {
        None => default.yfov,
        Some(d) => bounded("camera.yfov_deg", d, 0.01, 179.9)?.to_radians(),
    };
    // In the scene's own coordinates, where the renderer's f32 camera lives.
    Camera::look_at_in_file((position, target, up), yfov, origin)
        .map_err(|e| ApiError::Unprocessable(e.to_string()))
}
