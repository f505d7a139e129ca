//! Scenes built in code for the tests: exact answers are known for these.
#![allow(dead_code)]

#[cfg(unix)]
pub mod server;

use glam::Vec3;
use trirad::render::Image;
use trirad::scene::{Camera, Material, MaterialId, Polygon, Scene};
use trirad::Rgb;

/// A quad from four corners, counter-clockwise seen from its front.
pub fn quad(c: [Vec3; 4], material: u32, emission: Rgb) -> Polygon {
    Polygon::new(&c, MaterialId(material), emission, String::new()).expect("test quad is not degenerate")
}

/// The six inward-facing faces of the box `[lo, hi]`, one quad each.
pub fn box_faces(lo: Vec3, hi: Vec3, material: u32, emission: Rgb) -> Vec<Polygon> {
    let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let (a, b) = (lo, hi);
    vec![
        // floor (y = lo, normal +y)
        quad([v(a.x, a.y, a.z), v(a.x, a.y, b.z), v(b.x, a.y, b.z), v(b.x, a.y, a.z)], material, emission),
        // ceiling (normal -y)
        quad([v(a.x, b.y, a.z), v(b.x, b.y, a.z), v(b.x, b.y, b.z), v(a.x, b.y, b.z)], material, emission),
        // back z = lo (normal +z)
        quad([v(a.x, a.y, a.z), v(b.x, a.y, a.z), v(b.x, b.y, a.z), v(a.x, b.y, a.z)], material, emission),
        // front z = hi (normal -z)
        quad([v(a.x, a.y, b.z), v(a.x, b.y, b.z), v(b.x, b.y, b.z), v(b.x, a.y, b.z)], material, emission),
        // left x = lo (normal +x)
        quad([v(a.x, a.y, a.z), v(a.x, b.y, a.z), v(a.x, b.y, b.z), v(a.x, a.y, b.z)], material, emission),
        // right x = hi (normal -x)
        quad([v(b.x, a.y, a.z), v(b.x, a.y, b.z), v(b.x, b.y, b.z), v(b.x, b.y, a.z)], material, emission),
    ]
}

/// A closed unit-ish box whose every face emits `e` and reflects `rho` (Lambertian): the exact
/// radiance everywhere is `e / (1 - rho)`.
pub fn furnace(e: f32, rho: f32) -> Scene {
    let polygons = box_faces(Vec3::splat(-1.0), Vec3::splat(1.0), 0, Rgb::splat(e));
    Scene::new(
        polygons,
        vec![Material::lambertian("walls", Rgb::splat(rho))],
        Camera::look_at(Vec3::new(0.2, 0.1, 0.8), Vec3::new(-0.3, -0.2, -1.0), Vec3::Y, 1.2),
    )
}

/// The scene with every vertex and the camera moved by `f` (an affine map) and camera
/// directions by `r` (its linear part, rotation only).
pub fn transform(s: &Scene, f: &dyn Fn(Vec3) -> Vec3, r: &dyn Fn(Vec3) -> Vec3) -> Scene {
    let polygons = s
        .polygons
        .iter()
        .map(|p| {
            let c: Vec<Vec3> = p.corners().iter().map(|&c| f(c)).collect();
            Polygon::new(&c, p.material, p.emission, p.node_name.clone()).expect("moved polygon")
        })
        .collect();
    let camera = Camera {
        position: f(s.camera.position),
        forward: r(s.camera.forward).normalize(),
        up: r(s.camera.up).normalize(),
        yfov: s.camera.yfov,
    };
    Scene { polygons, camera, ..s.clone() }
}

/// A GLB (binary glTF) of a JSON document and its binary chunk, each padded to four bytes.
pub fn glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut json = json.to_vec();
    json.resize(json.len().next_multiple_of(4), b' ');
    let mut bin = bin.to_vec();
    bin.resize(bin.len().next_multiple_of(4), 0);
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bin);
    out
}

/// A GLB of glTF document `doc` whose buffer views are `views`, in order, each starting on four
/// bytes: `doc`'s `bufferViews` and `buffers` are written here, so accessors name views by
/// index and no offset is counted by hand.
pub fn glb_with_views(mut doc: serde_json::Value, views: &[impl AsRef<[u8]>]) -> Vec<u8> {
    let mut bin = Vec::new();
    let mut table = Vec::new();
    for view in views {
        bin.resize(bin.len().next_multiple_of(4), 0);
        let view = view.as_ref();
        table.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": view.len()}));
        bin.extend_from_slice(view);
    }
    doc["bufferViews"] = serde_json::Value::Array(table);
    doc["buffers"] = serde_json::json!([{"byteLength": bin.len()}]);
    glb(&serde_json::to_vec(&doc).expect("JSON"), &bin)
}

/// Little-endian bytes of `values` (vertex and index data for [`glb_with_views`]).
pub fn bytes<T: Copy, const N: usize>(values: &[T], to_le: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    values.iter().flat_map(|&v| to_le(v)).collect()
}

/// Peak resident set size of this process in MB (`VmHWM` of /proc/self/status), where Linux
/// reports it.
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1000.0)
}

/// Relative RMSE against a noisy reference with the reference's own noise taken out:
/// `E[(a - r)²] = (a - t)² + Var(r)`, so the error against the truth `t` is estimated by
/// subtracting the reference's per-pixel variance of the mean.
pub fn rel_rmse_denoised(image: &Image, reference: &Image, variance: &Image) -> f32 {
    let mut se = 0.0f64;
    let mut var = 0.0f64;
    let mut mean = 0.0f64;
    for ((a, r), v) in image.pixels.iter().zip(&reference.pixels).zip(&variance.pixels) {
        let (a, r) = (a.min_scalar(1.0), r.min_scalar(1.0));
        let d = a - r;
        se += ((d.r * d.r + d.g * d.g + d.b * d.b) / 3.0) as f64;
        if r.max_channel() < 1.0 && v.is_finite() {
            var += v.mean() as f64;
        }
        mean += r.mean() as f64;
    }
    let n = image.pixels.len() as f64;
    (((se - var) / n).max(0.0).sqrt() / (mean / n)) as f32
}

/// How a render agrees with the path tracer (see [`against_path_tracer`]).
pub struct Agreement {
    /// Relative RMSE with the reference's own noise taken out.
    pub rmse: f32,
    /// Relative RMSE as measured, noise included.
    pub raw: f32,
    /// Mean luminance of the render over the reference's.
    pub ratio: f32,
}

/// The path tracer's render of `scene` under `params`, and the variance of each pixel's mean.
pub fn path_traced(scene: &Scene, params: &trirad::reference::ReferenceParams) -> (Image, Image) {
    let tracer = trirad::geometry::Tracer::new(scene);
    trirad::reference::render_reference_with_variance(scene, &tracer, params, &|| false).expect("reference")
}

/// The inverse of `Camera::ray_direction`: image coordinates in pixels (x right, y down) of the
/// 3-D point `p`, for a `w x h` image.
pub fn project(cam: &Camera, p: Vec3, w: u32, h: u32) -> (f32, f32) {
    let d = p - cam.position;
    let z = d.dot(cam.forward);
    let th = (0.5 * cam.yfov).tan();
    let tw = th * w as f32 / h as f32;
    let x = d.dot(cam.right()) / z / tw;
    let y = d.dot(cam.up) / z / th;
    (0.5 * (x + 1.0) * w as f32, 0.5 * (1.0 - y) * h as f32)
}

/// `image`, a render of `scene`, against the path tracer's render of it under `params`.
pub fn against_path_tracer(
    scene: &Scene,
    image: &Image,
    params: &trirad::reference::ReferenceParams,
) -> Agreement {
    let (reference, variance) = path_traced(scene, params);
    Agreement {
        rmse: rel_rmse_denoised(image, &reference, &variance),
        raw: trirad::render::relative_rmse(image, &reference),
        ratio: image.mean_luminance() / reference.mean_luminance(),
    }
}

/// `image` encoded as PNG.
pub fn png(image: image::DynamicImage) -> Vec<u8> {
    let mut out = Vec::new();
    image.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png).expect("PNG encodes");
    out
}

/// `scenes/cornell.gltf` as glTF JSON with its whole scene under one more root node translated
/// by `offset`: the box as a file far from the origin would hold it.
pub fn cornell_gltf_moved(offset: [f64; 3]) -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/cornell.gltf");
    let text = std::fs::read_to_string(path).expect("scenes/cornell.gltf is in the checkout");
    let mut doc: serde_json::Value = serde_json::from_str(&text).expect("scenes/cornell.gltf is JSON");
    let scene = doc["scene"].as_u64().unwrap_or(0) as usize;
    let roots = doc["scenes"][scene]["nodes"].clone();
    let Some(nodes) = doc["nodes"].as_array_mut() else { panic!("scenes/cornell.gltf has no nodes") };
    nodes.push(serde_json::json!({"name": "offset", "translation": offset, "children": roots}));
    let root = nodes.len() - 1;
    doc["scenes"][scene]["nodes"] = serde_json::json!([root]);
    doc.to_string()
}
