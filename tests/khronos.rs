//! The Khronos glTF samples Debian ships in `assimp-testmodels` (which `.ci/run` installs): each
//! renders with its textures and camera and agrees with the path tracer. Without the package
//! the tests say so and pass, unless `TRIRAD_REQUIRE_SAMPLES` is set (as `.ci/run` sets it).

mod common;

use std::path::{Path, PathBuf};

use trirad::pipeline::{apply_lights, render_scene, RenderSettings};
use trirad::reference::ReferenceParams;
use trirad::rgb::Rgb;
use trirad::scene::{load_path, Sky};
use trirad::solver::{Quality, Silent};

const MODELS: &str = "/usr/share/assimp/models/glTF2";

fn model(rel: &str) -> Option<PathBuf> {
    let path = Path::new(MODELS).join(rel);
    if path.exists() {
        return Some(path);
    }
    assert!(std::env::var_os("TRIRAD_REQUIRE_SAMPLES").is_none(), "{} is missing", path.display());
    eprintln!("skipped: {} is missing (Debian package assimp-testmodels)", path.display());
    None
}

/// Relative RMSE (reference noise removed) of a render under a sky against the path tracer.
fn under_sky(path: &Path, quality: Quality, size: u32, spp: u32) -> (f32, Vec<String>) {
    let mut scene = load_path(path).expect("the sample loads");
    let settings = RenderSettings {
        width: size,
        height: size,
        params: quality.params(),
        sky: Some(Sky::Gradient { zenith: Rgb::new(0.8, 0.9, 1.0), horizon: Rgb::new(0.5, 0.45, 0.4) }),
        ..RenderSettings::default()
    };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    apply_lights(&mut scene, &settings);
    let params = ReferenceParams { width: size, height: size, spp, seed: 2, max_depth: 16 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    let rmse = a.rmse;
    eprintln!("{}: rel RMSE {rmse:.4}", path.display());
    (rmse, ours.stats.warnings)
}

#[test]
fn textured_boxes_agree_with_the_path_tracer() {
    for rel in [
        "BoxTextured-glTF/BoxTextured.gltf",
        "BoxTextured-glTF-Binary/BoxTextured.glb",
        "BoxTextured-glTF-Embedded/BoxTextured.gltf",
        "textureTransform/TextureTransformTest.gltf",
    ] {
        let Some(path) = model(rel) else { return };
        let (rmse, warnings) = under_sky(&path, Quality::Normal, 96, 128);
        assert!(rmse < 0.10, "{rel}: relative RMSE {rmse}");
        assert!(!warnings.iter().any(|w| w.contains("texture")), "{rel}: {warnings:?}");
    }
}

#[test]
fn the_cameras_sample_is_seen_through_its_camera() {
    let Some(path) = model("cameras/Cameras.gltf") else { return };
    let scene = load_path(&path).expect("loads");
    assert!(!scene.warnings.iter().any(|w| w.contains("no camera")), "{:?}", scene.warnings);
    let (rmse, _) = under_sky(&path, Quality::Normal, 64, 128);
    assert!(rmse < 0.10, "relative RMSE {rmse}");
}

#[test]
fn the_engine_under_a_sky_agrees_with_the_path_tracer_at_draft() {
    let Some(path) = model("2CylinderEngine-glTF-Binary/2CylinderEngine.glb") else { return };
    let (rmse, warnings) = under_sky(&path, Quality::Draft, 64, 64);
    assert!(rmse < 0.15, "relative RMSE {rmse}");
    assert!(!warnings.iter().any(|w| w.starts_with("no emitter")), "{warnings:?}");
}
