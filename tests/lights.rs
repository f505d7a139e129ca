//! Lights that are not surfaces: glTF's punctual lights (imported in radiometric units at
//! 683 lm/W) and the sky, against the path tracer, and re-lit from a solved hierarchy.

mod common;

use std::collections::BTreeMap;

use glam::Vec3;
use serde_json::{json, Value};
use trirad::geometry::Tracer;
use trirad::pipeline::{relight, render_scene, solve_scene, view_scene_keeping, RenderSettings};
use trirad::reference::ReferenceParams;
use trirad::render::relative_rmse;
use trirad::rgb::Rgb;
use trirad::scene::{load_slice, samples, Light, LightShape, Scene, Sky};
use trirad::solver::Silent;

fn sample_json(name: &str) -> Value {
    serde_json::from_slice(samples::get(name).expect("sample exists")).expect("sample is JSON")
}

/// The Cornell box with its lamp dark and `lights` on nodes `nodes` (glTF JSON), the
/// extension marked required as Blender marks it.
fn cornell_with(lights: Value, nodes: Vec<Value>) -> Scene {
    let mut g = sample_json("cornell");
    for m in g["materials"].as_array_mut().expect("materials") {
        if m["name"] == "light" {
            m["emissiveFactor"] = json!([0.0, 0.0, 0.0]);
        }
    }
    g["extensionsUsed"] = json!(["KHR_lights_punctual", "KHR_materials_emissive_strength"]);
    g["extensionsRequired"] = json!(["KHR_lights_punctual"]);
    g["extensions"] = json!({ "KHR_lights_punctual": { "lights": lights } });
    for n in nodes {
        let nodes = g["nodes"].as_array_mut().expect("nodes");
        nodes.push(n);
        let index = nodes.len() - 1;
        g["scenes"][0]["nodes"].as_array_mut().expect("scene nodes").push(json!(index));
    }
    load_slice(&serde_json::to_vec(&g).expect("JSON")).expect("the scene loads")
}

/// A bulb under the Cornell ceiling: 30 W/sr, warm.
fn cornell_bulb() -> Scene {
    cornell_with(
        json!([{ "name": "bulb", "type": "point", "color": [1.0, 0.85, 0.6], "intensity": 683.0 * 30.0 }]),
        vec![json!({ "name": "bulb node", "translation": [2.78, 4.8, -2.795],
                      "extensions": { "KHR_lights_punctual": { "light": 0 } } })],
    )
}

/// A spot under the Cornell ceiling pointing down (local -Z turned to -Y).
fn cornell_spot() -> Scene {
    let h = std::f32::consts::FRAC_1_SQRT_2;
    cornell_with(
        json!([{ "name": "spot", "type": "spot", "color": [1.0, 1.0, 1.0], "intensity": 683.0 * 60.0,
                 "spot": { "innerConeAngle": 0.3, "outerConeAngle": 0.6 } }]),
        vec![json!({ "name": "spot node", "translation": [2.78, 5.2, -2.795], "rotation": [-h, 0.0, 0.0, h],
                      "extensions": { "KHR_lights_punctual": { "light": 0 } } })],
    )
}

/// Error of a `normal` render at 128x128 against a 512-spp reference with its own noise taken
/// out, and the ratio of mean luminances.
fn agreement(what: &str, scene: &Scene) -> (f32, f32) {
    let settings = RenderSettings { width: 128, height: 128, ..RenderSettings::default() };
    let ours = render_scene(scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 128, height: 128, spp: 512, seed: 7, max_depth: 64 };
    let a = common::against_path_tracer(scene, &ours.image, &params);
    let (rmse, ratio) = (a.rmse, a.ratio);
    eprintln!("{what}: rel RMSE {rmse:.4} (raw {:.4}), mean ratio {ratio:.4}", a.raw);
    (rmse, ratio)
}

#[test]
fn punctual_lights_import_in_radiometric_units_at_683_lumens_per_watt() {
    let h = std::f32::consts::FRAC_1_SQRT_2;
    // Blender's default 1000 W lamp is exported as 1000 / 4π · 683 = 54,351 cd.
    let scene = cornell_with(
        json!([
            { "name": "Light", "type": "point", "color": [1.0, 1.0, 1.0], "intensity": 54351.4, "range": 20.0 },
            { "name": "Spot", "type": "spot", "color": [1.0, 0.5, 0.25], "intensity": 683.0,
              "spot": { "innerConeAngle": 0.2, "outerConeAngle": 0.5 } },
            { "name": "Sun", "type": "directional", "color": [1.0, 1.0, 1.0], "intensity": 6.83 }
        ]),
        vec![
            json!({ "name": "lamp", "translation": [1.0, 2.0, -3.0], "extensions": { "KHR_lights_punctual": { "light": 0 } } }),
            json!({ "name": "spot lamp", "translation": [2.0, 5.0, -2.0], "rotation": [-h, 0.0, 0.0, h],
                    "extensions": { "KHR_lights_punctual": { "light": 1 } } }),
            json!({ "name": "sun", "extensions": { "KHR_lights_punctual": { "light": 2 } } }),
        ],
    );
    assert_eq!(scene.lights.len(), 3);
    let (point, spot, sun) = (&scene.lights[0], &scene.lights[1], &scene.lights[2]);
    assert_eq!((point.name.as_str(), point.node_name.as_str()), ("Light", "lamp"));
    let watts_per_sr = 1000.0 / (4.0 * std::f32::consts::PI);
    assert!((point.intensity.r - watts_per_sr).abs() < 1e-3 * watts_per_sr, "{:?}", point.intensity);
    match point.shape {
        LightShape::Point { position, range } => {
            assert!((position - Vec3::new(1.0, 2.0, -3.0)).length() < 1e-5 && range == 20.0)
        }
        other => panic!("expected a point light, got {other:?}"),
    }
    assert!((spot.intensity.g - 0.5).abs() < 1e-6 && (spot.intensity.b - 0.25).abs() < 1e-6);
    match spot.shape {
        LightShape::Spot { direction, cos_inner, cos_outer, .. } => {
            assert!((direction - Vec3::NEG_Y).length() < 1e-5, "the node's -Z turned down: {direction}");
            assert!((cos_inner - 0.2f32.cos()).abs() < 1e-6 && (cos_outer - 0.5f32.cos()).abs() < 1e-6);
        }
        other => panic!("expected a spot light, got {other:?}"),
    }
    assert!((sun.intensity.r - 0.01).abs() < 1e-6, "6.83 lx is 0.01 W/m²");
    assert!(
        matches!(sun.shape, LightShape::Directional { direction } if (direction - Vec3::NEG_Z).length() < 1e-6)
    );
    assert!(
        !scene.warnings.iter().any(|w| w.contains("no emitter")),
        "lights are emitters: {:?}",
        scene.warnings
    );
}

#[test]
fn bad_punctual_lights_are_clear_errors() {
    let node = || vec![json!({ "name": "n", "extensions": { "KHR_lights_punctual": { "light": 0 } } })];
    for (light, expect) in [
        (json!({ "type": "point", "intensity": -1.0 }), "non-negative"),
        (json!({ "type": "point", "range": 0.0 }), "range"),
        (json!({ "type": "spot", "spot": { "innerConeAngle": 0.8, "outerConeAngle": 0.5 } }), "cone"),
        (json!({ "type": "spot" }), "spot"),
        (json!({ "type": "laser" }), "lights[0].type"),
    ] {
        let mut g = sample_json("cornell");
        g["extensionsUsed"] = json!(["KHR_lights_punctual"]);
        g["extensions"] = json!({ "KHR_lights_punctual": { "lights": [light] } });
        g["nodes"].as_array_mut().expect("nodes").extend(node());
        let n = g["nodes"].as_array().expect("nodes").len() - 1;
        g["scenes"][0]["nodes"].as_array_mut().expect("scene nodes").push(json!(n));
        match load_slice(&serde_json::to_vec(&g).expect("JSON")) {
            Err(e) => {
                eprintln!("{e}");
                assert!(e.to_string().contains(expect), "{e} should mention {expect}")
            }
            Ok(_) => panic!("a light with {expect} out of range loaded"),
        }
    }
}

#[test]
fn a_point_light_agrees_with_the_path_tracer() {
    let (rmse, ratio) = agreement("cornell, point light", &cornell_bulb());
    assert!(rmse < 0.06, "relative RMSE {rmse}");
    assert!((ratio - 1.0).abs() < 0.04, "mean ratio {ratio}");
}

#[test]
fn a_spot_light_agrees_with_the_path_tracer() {
    let (rmse, ratio) = agreement("cornell, spot light", &cornell_spot());
    // Measured 0.101 and 0.964: the light the lit disk on the floor sends on comes out some 4%
    // short on the walls and ceiling.
    assert!(rmse < 0.12, "relative RMSE {rmse}");
    assert!((ratio - 1.0).abs() < 0.05, "mean ratio {ratio}");
}

#[test]
fn a_sun_and_a_sky_light_a_glossy_square_as_the_path_tracer_does() {
    // The Figure 9 square (α = 25) with its lamp dark, in the open: a sun at 60° from the
    // zenith and a blue-to-warm sky, both reflected by the glossy lobe toward the eye.
    let mut scene = load_slice(samples::get("fig9-alpha25").expect("sample")).expect("loads");
    for p in &mut scene.polygons {
        p.emission = Rgb::BLACK;
    }
    let sun = Vec3::new(0.3, -0.5, 0.8).normalize();
    scene.lights.push(Light {
        name: "sun".into(),
        node_name: String::new(),
        shape: LightShape::Directional { direction: sun },
        intensity: Rgb::new(3.0, 2.8, 2.5),
    });
    let sky = Sky::Gradient { zenith: Rgb::new(0.2, 0.3, 0.6), horizon: Rgb::new(0.6, 0.55, 0.5) };
    scene.set_sky(Some(sky.lights()));
    let (rmse, ratio) = agreement("fig9-alpha25, sun and sky", &scene);
    assert!(rmse < 0.06, "relative RMSE {rmse}");
    assert!((ratio - 1.0).abs() < 0.03, "mean ratio {ratio}");
}

#[test]
fn point_lights_and_the_sky_re_light_from_the_solved_hierarchy() {
    let mut scene = cornell_bulb();
    scene.set_sky(Some(Sky::Uniform(Rgb::splat(0.5)).lights()));
    let tracer = Tracer::new(&scene);
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let solved = solve_scene(&scene, &tracer, &settings.params, &Silent).expect("solve");
    let (first, kept) = view_scene_keeping(&scene, &tracer, &solved, &settings, &Silent).expect("view");
    let lights: BTreeMap<String, Rgb> =
        [("bulb".to_string(), Rgb::new(5.0, 40.0, 10.0)), ("sky".to_string(), Rgb::new(2.0, 1.0, 0.5))]
            .into_iter()
            .collect();
    let mut relit_scene = scene.clone();
    assert!(relit_scene.override_lights(&lights).is_empty(), "the bulb and the sky are named");
    let relit = relight(&relit_scene, &solved, &settings.params, &Silent).expect("relight");
    let fast = kept.relit(&relit);
    let fresh = render_scene(&relit_scene, &settings, &Silent).expect("fresh");
    let d = relative_rmse(&fast.image, &fresh.image);
    // The same links, direct light and per-pixel work: equal to rounding.
    assert!(d < 1e-3, "re-lit kept view vs fresh render: {d}");
    assert!(relative_rmse(&fast.image, &first.image) > 0.05, "the new light shows");
}

#[test]
fn a_point_light_in_a_closed_box_conserves_energy() {
    // All of a point light's power Φ = 4π I lands on the walls of a closed box; with reflectance
    // ρ they send out ρ Φ / (1 - ρ) in all, so the area-mean outgoing radiance is
    // ρ Φ / ((1 - ρ) π A), whatever the light's position.
    let (rho, intensity) = (0.6f32, 3.0f32);
    let mut scene = common::furnace(0.0, rho);
    scene.lights.push(Light {
        name: "bulb".into(),
        node_name: String::new(),
        shape: LightShape::Point { position: Vec3::new(0.3, -0.2, 0.1), range: f32::INFINITY },
        intensity: Rgb::splat(intensity),
    });
    let tracer = Tracer::new(&scene);
    let params = trirad::solver::Quality::Normal.params();
    let (h, _) = trirad::solver::solve(&scene, &tracer, &params, &Silent).expect("solve");
    let (mut sum, mut area) = (0.0f64, 0.0f64);
    for p in h.patches.iter().filter(|p| p.is_leaf()) {
        sum += f64::from(p.b.r) * f64::from(p.geom.area);
        area += f64::from(p.geom.area);
    }
    let direct: f64 = (0..h.patches.len() as u32)
        .filter(|&p| h.patches[p as usize].is_leaf())
        .map(|p| f64::from(h.direct.irradiance_of(p).r) * f64::from(h.patches[p as usize].geom.area))
        .sum();
    let power = 4.0 * std::f64::consts::PI * f64::from(intensity);
    eprintln!("direct power {direct:.4} of {power:.4}");
    // The elements' stratified shadow-ray means: the light's whole power, nothing lost.
    assert!((direct / power - 1.0).abs() < 0.005, "direct power {direct} of {power}");
    let mean = sum / area;
    let phi = 4.0 * std::f64::consts::PI * f64::from(intensity);
    let exact = f64::from(rho) * phi / ((1.0 - f64::from(rho)) * std::f64::consts::PI * area);
    eprintln!("closed box, point light: mean radiance {mean:.5}, exact {exact:.5}");
    // Measured 0.7399 against 0.75: what the links lose between the walls, as for area emitters.
    assert!((mean / exact - 1.0).abs() < 0.02, "mean {mean} vs exact {exact}");
}

/// A grey floor square (x, z in [-1, 1]) and, 0.05 above it, four white panels over its
/// quadrants with a cross-shaped gap between them, seen from above under a uniform sky.
fn panels_over_a_floor() -> Scene {
    let quad =
        |x0: f32, x1: f32, z0: f32, z1: f32, y: f32| vec![[x0, y, z1], [x1, y, z1], [x1, y, z0], [x0, y, z0]];
    let mut corners = quad(-1.0, 1.0, -1.0, 1.0, 0.0);
    for (x0, z0) in [(-1.2, -1.2), (0.2, -1.2), (-1.2, 0.2), (0.2, 0.2)] {
        corners.extend(quad(x0, x0 + 1.0, z0, z0 + 1.0, 0.05));
    }
    let indices: Vec<u16> = (0..5u16).flat_map(|q| [0, 1, 2, 0, 2, 3].map(|i| 4 * q + i)).collect();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "panels", "mesh": 0},
            {"name": "camera", "camera": 0, "translation": [0.0, 3.0, 0.0], "rotation": [-h, 0.0, 0.0, h]}
        ],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": 0}, "indices": 1, "material": 0},
            {"attributes": {"POSITION": 0}, "indices": 2, "material": 1}
        ]}],
        "materials": [
            {"name": "grey", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1.0], "metallicFactor": 0.0}},
            {"name": "white", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0}}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 20, "type": "VEC3",
             "min": [-1.2, 0.0, -1.2], "max": [1.2, 0.05, 1.2]},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 1, "byteOffset": 12, "componentType": 5123, "count": 24, "type": "SCALAR"}
        ]
    });
    let views =
        [common::bytes(corners.as_flattened(), f32::to_le_bytes), common::bytes(&indices, u16::to_le_bytes)];
    let mut scene = load_slice(&common::glb_with_views(doc, &views)).expect("loads");
    scene.set_sky(Some(Sky::Uniform(Rgb::splat(1.0)).lights()));
    scene
}

#[test]
fn a_floor_sees_the_sky_through_a_gap_between_panels() {
    // The floor is one polygon, its centre open to the sky, most of it under the panels: no
    // link splits it, so the sky's own test must, or its mean darkens the gap to a fraction.
    let scene = panels_over_a_floor();
    assert_eq!(scene.polygons.len(), 5);
    let (rmse, ratio) = agreement("floor under panels, sky", &scene);
    assert!(rmse < 0.06, "relative RMSE {rmse}");
    assert!((ratio - 1.0).abs() < 0.03, "mean ratio {ratio}");
}
