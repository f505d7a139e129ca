//! Base colour textures: each element's transport reflectance is the texture's mean over its own
//! texture coordinates, the image and the path tracer read the texel at each point, and
//! `KHR_texture_transform` and the sampler's wrap modes move the texture as glTF defines.

mod common;

use serde_json::{json, Value};
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::reference::ReferenceParams;
use trirad::rgb::Rgb;
use trirad::scene::{load_slice, Scene, Sky};
use trirad::solver::Silent;

/// A `n` x `n` checker PNG: white where `(x + y)` is even, black elsewhere.
fn checker_png(n: u32) -> Vec<u8> {
    let img = image::RgbImage::from_fn(n, n, |x, y| {
        if (x + y) % 2 == 0 {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb([0, 0, 0])
        }
    });
    common::png(image::DynamicImage::ImageRgb8(img))
}

/// Two floor squares side by side (x in [-1, 0] and [0, 1], z in [-1, 1], facing +Y), each two
/// triangles, mapped to the left and the right half of a texture through `texture_info`, with
/// a camera looking straight down.
fn floor(texture_info: Value, png: &[u8]) -> Scene {
    floor_with(texture_info, png, json!({"baseColorFactor": [0.9, 0.9, 0.9, 1.0]}))
}

/// As [`floor`], with `material` merged into the floor material (its factor, its alpha mode).
fn floor_with(texture_info: Value, png: &[u8], material: Value) -> Scene {
    let positions: [[f32; 3]; 6] = [
        [-1.0, 0.0, 1.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [-1.0, 0.0, -1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, -1.0],
    ];
    let uvs: [[f32; 2]; 6] = [[0.0, 1.0], [0.5, 1.0], [0.5, 0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 0.0]];
    let indices: [u16; 12] = [0, 1, 2, 0, 2, 3, 1, 4, 5, 1, 5, 2];
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let mut doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_transform"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "floor", "mesh": 0},
            {"name": "camera", "camera": 0, "translation": [0.0, 2.5, 0.0], "rotation": [-h, 0.0, 0.0, h]}
        ],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.9, "znear": 0.01}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [{"name": "checker", "pbrMetallicRoughness": {
            "baseColorTexture": texture_info, "metallicFactor": 0.0, "roughnessFactor": 1.0}}],
        "textures": [{"source": 0, "sampler": 0}],
        "samplers": [{"magFilter": 9728, "wrapS": 10497, "wrapT": 10497}],
        "images": [{"bufferView": 3, "mimeType": "image/png"}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 6, "type": "VEC3", "min": [-1.0, 0.0, -1.0], "max": [1.0, 0.0, 1.0]},
            {"bufferView": 1, "componentType": 5126, "count": 6, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 12, "type": "SCALAR"}
        ]
    });
    let m = &mut doc["materials"][0];
    for (k, v) in material.as_object().expect("an object") {
        if k == "baseColorFactor" {
            m["pbrMetallicRoughness"][k] = v.clone();
        } else {
            m[k] = v.clone();
        }
    }
    let views = [
        common::bytes(positions.as_flattened(), f32::to_le_bytes),
        common::bytes(uvs.as_flattened(), f32::to_le_bytes),
        common::bytes(&indices, u16::to_le_bytes),
        png.to_vec(),
    ];
    let glb = common::glb_with_views(doc, &views);
    let mut scene = load_slice(&glb).expect("loads");
    scene.set_sky(Some(Sky::Uniform(Rgb::splat(1.0)).lights()));
    scene
}

/// A 1x2 texture: the left texel white, the right one black.
fn halves_png() -> Vec<u8> {
    let img =
        image::RgbImage::from_fn(2, 1, |x, _| if x == 0 { image::Rgb([255; 3]) } else { image::Rgb([0; 3]) });
    common::png(image::DynamicImage::ImageRgb8(img))
}

#[test]
fn each_polygon_reflects_the_mean_of_its_own_part_of_the_texture() {
    let scene = floor(json!({"index": 0}), &halves_png());
    assert_eq!(scene.polygons.len(), 2, "each square's two triangles merge into a quad");
    let left = scene.diffuse_of(&scene.polygons[0]);
    let right = scene.diffuse_of(&scene.polygons[1]);
    // Nearest-texel sampling is not what a bilinear lookup gives between the two texel
    // centres: the left square averages 1 down to 0.5 at its edge, the right one mirrors it.
    eprintln!("left {left:?}, right {right:?}");
    assert!(left.r > 0.6 && right.r < 0.3, "left {left:?}, right {right:?}");
    assert!((left.r + right.r - 0.9).abs() < 0.02, "the two halves share the factor 0.9: {left:?} {right:?}");
}

#[test]
fn the_image_shows_the_texture_and_agrees_with_the_path_tracer() {
    let scene = floor(json!({"index": 0}), &checker_png(8));
    let settings = RenderSettings { width: 96, height: 96, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 96, height: 96, spp: 256, seed: 3, max_depth: 16 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    let rmse = a.rmse;
    eprintln!("textured floor: rel RMSE {rmse:.4} (raw {:.4})", a.raw);
    assert!(rmse < 0.08, "relative RMSE {rmse}");
    // The checker shows (bilinear between texel centres): dark and bright pixels, not one grey.
    let lum: Vec<f32> = ours.image.pixels.iter().map(|p| p.mean()).collect();
    let bright = lum.iter().filter(|&&l| l > 0.6).count();
    let dark = lum.iter().filter(|&&l| l < 0.3).count();
    eprintln!("bright {bright}, dark {dark} of {}", lum.len());
    assert!(bright > lum.len() / 5 && dark > lum.len() / 10, "bright {bright}, dark {dark} of {}", lum.len());
}

#[test]
fn a_texture_transform_moves_the_texture() {
    let plain = floor(json!({"index": 0}), &halves_png());
    // Offset by half the texture: the halves swap.
    let moved = floor(
        json!({"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0.0]}}}),
        &halves_png(),
    );
    let (l0, r0) = (plain.diffuse_of(&plain.polygons[0]), plain.diffuse_of(&plain.polygons[1]));
    let (l1, r1) = (moved.diffuse_of(&moved.polygons[0]), moved.diffuse_of(&moved.polygons[1]));
    assert!((l1.r - r0.r).abs() < 0.02 && (r1.r - l0.r).abs() < 0.02, "{l0:?} {r0:?} -> {l1:?} {r1:?}");
}

#[test]
fn a_cut_out_texture_lets_rays_through_its_holes() {
    // The left texel opaque, the right one a hole; a dark floor under a bright sky.
    let img = image::RgbaImage::from_fn(2, 1, |x, _| {
        if x == 0 {
            image::Rgba([255; 4])
        } else {
            image::Rgba([255, 255, 255, 0])
        }
    });
    let png = common::png(image::DynamicImage::ImageRgba8(img));
    let scene = floor_with(
        json!({"index": 0}),
        &png,
        json!({"baseColorFactor": [0.3, 0.3, 0.3, 1.0], "alphaMode": "MASK", "alphaCutoff": 0.5}),
    );
    // Transport: bilinear coverage crosses the cutoff where the squares meet (and, wrapping,
    // at the outer edges), so the right square is all hole and reflects nothing.
    let (left, right) = (scene.diffuse_of(&scene.polygons[0]), scene.diffuse_of(&scene.polygons[1]));
    eprintln!("left {left:?}, right {right:?}");
    assert!((left.r - 0.3).abs() < 0.01 && right.r < 0.01, "left {left:?}, right {right:?}");
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    // The camera looks straight down: the image's left half is the floor (0.3 of the sky),
    // the right half mostly sky seen through the hole.
    let at = |x: u32, y: u32| ours.image.get(x, y).mean();
    assert!((at(16, 32) - 0.3).abs() < 0.05, "floor {}", at(16, 32));
    assert!((at(56, 32) - 1.0).abs() < 0.05, "through the hole {}", at(56, 32));
    let params = ReferenceParams { width: 64, height: 64, spp: 256, seed: 4, max_depth: 16 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    let rmse = a.rmse;
    eprintln!("cut-out floor: rel RMSE {rmse:.4}");
    assert!(rmse < 0.05, "relative RMSE {rmse}");
}

#[test]
fn an_emissive_texture_glows_only_where_it_is_bright() {
    let scene = floor_with(
        json!({"index": 0}),
        &halves_png(),
        json!({"baseColorFactor": [0.2, 0.2, 0.2, 1.0], "emissiveFactor": [1.0, 1.0, 1.0], "emissiveTexture": {"index": 0}}),
    );
    assert!(!scene.warnings.iter().any(|w| w.contains("emissive texture")), "{:?}", scene.warnings);
    // Transport: each square emits its own part's mean (bilinear between the texel centres).
    let (left, right) = (scene.polygons[0].emission, scene.polygons[1].emission);
    eprintln!("emission left {left:?}, right {right:?}");
    assert!((left.r - 0.75).abs() < 0.01 && (right.r - 0.25).abs() < 0.01, "left {left:?}, right {right:?}");
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    // The image follows the texel: bright near the white texel's centre, dark near the black's.
    let at = |x: u32, y: u32| ours.image.get(x, y).mean();
    assert!(at(16, 32) > 0.9 && at(48, 32) < 0.3, "white side {}, black side {}", at(16, 32), at(48, 32));
    let params = ReferenceParams { width: 64, height: 64, spp: 256, seed: 6, max_depth: 16 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    let rmse = a.rmse;
    eprintln!("emissive floor: rel RMSE {rmse:.4}");
    assert!(rmse < 0.05, "relative RMSE {rmse}");
}

/// One floor quad (x, z in [-1, 1], facing +Y) over the whole of texture `png`, a white
/// ceiling quad at `y = 1` facing down, a narrow spot at `(-0.5, 0.9, 0)` pointing down onto
/// the floor's left half, and a camera on the floor looking up at the ceiling: all the ceiling
/// receives is what the floor's lit part reflects.
fn floor_under_a_spot(png: &[u8]) -> Scene {
    let positions: [[f32; 3]; 8] = [
        [-1.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, -1.0],
        [-1.0, 0.0, -1.0],
        [-1.0, 1.0, 1.0],
        [-1.0, 1.0, -1.0],
        [1.0, 1.0, -1.0],
        [1.0, 1.0, 1.0],
    ];
    let uvs: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
    let indices: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [{"name": "spot", "type": "spot", "intensity": 20.0,
            "spot": {"innerConeAngle": 0.3, "outerConeAngle": 0.35}}]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3]}],
        "nodes": [
            {"name": "floor", "mesh": 0},
            {"name": "ceiling", "mesh": 1},
            {"name": "lamp", "translation": [-0.5, 0.9, 0.0], "rotation": [-h, 0.0, 0.0, h],
             "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"name": "camera", "camera": 0, "translation": [0.0, 0.02, 0.0], "rotation": [h, 0.0, 0.0, h]}
        ],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 1.4, "znear": 0.01}}],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]},
            {"primitives": [{"attributes": {"POSITION": 3}, "indices": 2, "material": 1}]}
        ],
        "materials": [
            {"name": "halves", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                "baseColorFactor": [0.9, 0.9, 0.9, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0}},
            {"name": "white", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                "metallicFactor": 0.0, "roughnessFactor": 1.0}}
        ],
        "textures": [{"source": 0, "sampler": 0}],
        "samplers": [{"magFilter": 9728, "wrapS": 33071, "wrapT": 33071}],
        "images": [{"bufferView": 3, "mimeType": "image/png"}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1.0, 0.0, -1.0], "max": [1.0, 0.0, 1.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 0, "byteOffset": 48, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1.0, 1.0, -1.0], "max": [1.0, 1.0, 1.0]}
        ]
    });
    let views = [
        common::bytes(positions.as_flattened(), f32::to_le_bytes),
        common::bytes(uvs.as_flattened(), f32::to_le_bytes),
        common::bytes(&indices, u16::to_le_bytes),
        png.to_vec(),
    ];
    load_slice(&common::glb_with_views(doc, &views)).expect("loads")
}

#[test]
fn each_element_reflects_its_own_part_of_the_texture() {
    // Left half white, right half black, on one polygon: the lit disc is on the white half,
    // so the floor sends the ceiling twice what the polygon's mean reflectance would.
    let img = image::RgbImage::from_fn(16, 1, |x, _| image::Rgb([if x < 8 { 255 } else { 0 }; 3]));
    let scene = floor_under_a_spot(&common::png(image::DynamicImage::ImageRgb8(img)));
    assert_eq!(scene.polygons.len(), 2, "floor and ceiling, each one quad");
    let floor = scene.diffuse_of(&scene.polygons[0]);
    assert!((floor.r - 0.45).abs() < 0.03, "the floor's mean reflectance {floor:?}");
    let settings = RenderSettings { width: 48, height: 48, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 48, height: 48, spp: 512, seed: 5, max_depth: 16 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    eprintln!(
        "ceiling over a half-white floor: rel RMSE {:.4} (raw {:.4}), mean ratio {:.3}",
        a.rmse, a.raw, a.ratio
    );
    assert!((a.ratio - 1.0).abs() < 0.05, "mean over the path tracer's {}", a.ratio);
    assert!(a.rmse < 0.08, "relative RMSE {}", a.rmse);
}
