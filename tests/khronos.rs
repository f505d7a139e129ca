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

#[test]
fn the_other_valid_samples_agree_with_the_path_tracer() {
    // Every other valid model of the package but ClearCoatTest (18,500 glossy patches: too slow
    // for the suite), at a small size.
    for rel in [
        "BoxBadNormals-glTF-Binary/BoxBadNormals.glb",
        "BoxTexcoords-glTF/boxTexcoords.gltf",
        "BoxTextured-glTF-pbrSpecularGlossiness/BoxTextured.gltf",
        "glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_04.gltf",
        "glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_06.gltf",
        "glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_15.gltf",
        "glTF-Sample-Models/AnimatedMorphCube-glTF/AnimatedMorphCube.gltf",
        "issue_3269/texcoord_crash.gltf",
        "simple_skin/simple_skin.gltf",
    ] {
        let Some(path) = model(rel) else { return };
        let (rmse, _) = under_sky(&path, Quality::Normal, 48, 128);
        assert!(rmse < 0.10, "{rel}: relative RMSE {rmse}");
    }
}

#[test]
fn the_broken_samples_are_refused_naming_the_problem() {
    for (rel, says) in [
        ("draco/2CylinderEngine.gltf", "KHR_draco_mesh_compression: compressed meshes are not supported"),
        ("BoxTextured-glTF-techniqueWebGL/BoxTextured.gltf", "KHR_technique_webgl"),
        ("BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb", "POSITION"),
        ("IndexOutOfRange/IndexOutOfRange.gltf", "index 255 past 24 vertices"),
        ("MissingBin/BoxTextured.gltf", "BoxTextured0.bin"),
        ("RecursiveNodes/RecursiveNodes.gltf", "node cycle"),
        ("TestNoRootNode/NoScene.gltf", "scene"),
        ("glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_00.gltf", "no surface geometry"),
        ("wrongTypes/badNumber.gltf", "expected f32"),
    ] {
        let Some(path) = model(rel) else { return };
        match load_path(&path) {
            Ok(_) => panic!("{rel} loaded"),
            Err(e) => assert!(e.to_string().contains(says), "{rel}: {e}"),
        }
    }
}
