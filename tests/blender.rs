//! Scenes exported by Blender 3.4's glTF exporter (tests/fixtures/blender, made by
//! make_fixtures.py there): its default scene with a textured floor and a sphere, lit by a
//! point, a spot and a sun lamp. The lamps' units come out as glTF defines them (W / 4π · 683
//! candela, W/m² · 683 lux), and each render agrees with the path tracer.

mod common;

use trirad::geometry::Tracer;
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::reference::{render_reference_with_variance, ReferenceParams};
use trirad::render::relative_rmse;
use trirad::scene::{load_path, LightShape, Scene};
use trirad::solver::Silent;

fn fixture(name: &str) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/blender").join(name);
    load_path(&path).expect("the Blender export loads")
}

#[test]
fn blender_lamps_arrive_in_gltf_units() {
    let four_pi = 4.0 * std::f32::consts::PI;
    let point = fixture("point.glb");
    assert_eq!(point.lights.len(), 1);
    assert!(matches!(point.lights[0].shape, LightShape::Point { .. }));
    // Blender's default lamp: 1000 W, exported as 54,351 cd: 1000 / 4π W/sr.
    assert!((point.lights[0].intensity.r - 1000.0 / four_pi).abs() < 0.01, "{:?}", point.lights[0]);
    let spot = fixture("spot.glb");
    match spot.lights[0].shape {
        LightShape::Spot { cos_inner, cos_outer, .. } => {
            // spot_size 1.2 and blend 0.3: outer cone 0.6, inner 0.6 (1 - 0.3).
            assert!((cos_outer - 0.6f32.cos()).abs() < 1e-5 && (cos_inner - 0.42f32.cos()).abs() < 1e-5);
        }
        other => panic!("expected a spot, got {other:?}"),
    }
    assert!((spot.lights[0].intensity.r - 2000.0 / four_pi).abs() < 0.01);
    let sun = fixture("sun.glb");
    assert!(matches!(sun.lights[0].shape, LightShape::Directional { .. }));
    // Strength 3 W/m², exported as 2049 lx.
    assert!((sun.lights[0].intensity.r - 3.0).abs() < 1e-4, "{:?}", sun.lights[0]);
    for s in [&point, &spot, &sun] {
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        assert!(s.materials.iter().any(|m| m.base_texture.is_some()), "the floor's image texture is read");
    }
}

#[test]
fn blender_scenes_agree_with_the_path_tracer() {
    for name in ["point.glb", "spot.glb", "sun.glb"] {
        let scene = fixture(name);
        let settings = RenderSettings { width: 96, height: 96, ..RenderSettings::default() };
        let ours = render_scene(&scene, &settings, &Silent).expect("render");
        let params = ReferenceParams { width: 96, height: 96, spp: 256, seed: 5, max_depth: 32 };
        let a = common::against_path_tracer(&scene, &ours.image, &params);
        let (rmse, ratio) = (a.rmse, a.ratio);
        eprintln!("{name}: rel RMSE {rmse:.4} (raw {:.4}), mean ratio {ratio:.4}", a.raw);
        // A Blender scene with a point lamp agrees with the path tracer to 5% in mean, 0.10 RMSE.
        assert!(rmse < 0.10, "{name}: relative RMSE {rmse}");
        assert!((ratio - 1.0).abs() < 0.05, "{name}: mean ratio {ratio}");
    }
}

#[test]
fn the_smooth_shaded_sphere_renders_without_facets() {
    let smooth = fixture("point.glb");
    let sphere: Vec<_> = smooth.polygons.iter().filter(|p| p.node_name == "Sphere").collect();
    assert!(!sphere.is_empty());
    // Blender's smooth shading exports per-vertex normals: corners of one facet differ.
    assert!(
        sphere.iter().all(|p| p.normals[0] != glam::Vec3::ZERO),
        "every sphere facet has shading normals"
    );
    assert!(sphere.iter().any(|p| (p.normals[0] - p.normals[1]).length() > 0.05));
    let mut flat = smooth.clone();
    for p in &mut flat.polygons {
        p.normals = [glam::Vec3::ZERO; 4];
    }
    let settings = RenderSettings { width: 96, height: 96, ..RenderSettings::default() };
    let a = render_scene(&smooth, &settings, &Silent).expect("render");
    let b = render_scene(&flat, &settings, &Silent).expect("render");
    // Against the path tracer, which shades with the same normals, over the sphere's part of
    // the view: the flat facets are an error the smooth render does not make.
    let tracer = Tracer::new(&smooth);
    let params = ReferenceParams { width: 96, height: 96, spp: 256, seed: 9, max_depth: 16 };
    let (reference, _) =
        render_reference_with_variance(&smooth, &tracer, &params, &|| false).expect("reference");
    let crop = |i: &trirad::render::Image| i.crop((74, 44), (96, 84));
    let (e_smooth, e_flat) = (
        relative_rmse(&crop(&a.image), &crop(&reference)),
        relative_rmse(&crop(&b.image), &crop(&reference)),
    );
    eprintln!("sphere against the path tracer: smooth {e_smooth:.4}, flat {e_flat:.4}");
    assert!(e_smooth < 0.8 * e_flat, "smooth {e_smooth} vs flat {e_flat}");
}

#[test]
fn the_blender_scene_under_a_sky_agrees_with_the_path_tracer() {
    // Its lamp off and a sky instead (a re-light by the light's name, then the sky).
    let mut scene = fixture("point.glb");
    let settings = RenderSettings {
        width: 96,
        height: 96,
        lights: [("Light".to_string(), trirad::rgb::Rgb::BLACK)].into_iter().collect(),
        sky: Some(trirad::scene::Sky::Gradient {
            zenith: trirad::rgb::Rgb::new(0.6, 0.75, 1.0),
            horizon: trirad::rgb::Rgb::new(0.9, 0.85, 0.8),
        }),
        ..RenderSettings::default()
    };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    assert!(trirad::pipeline::apply_lights(&mut scene, &settings).is_empty(), "the lamp is named Light");
    let params = ReferenceParams { width: 96, height: 96, spp: 256, seed: 8, max_depth: 32 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    let (rmse, ratio) = (a.rmse, a.ratio);
    eprintln!("point.glb under a sky: rel RMSE {rmse:.4}, mean ratio {ratio:.4}");
    assert!(rmse < 0.10, "relative RMSE {rmse}");
    assert!((ratio - 1.0).abs() < 0.05, "mean ratio {ratio}");
}
