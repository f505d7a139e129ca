//! glTF import: the sample scenes, the conventions of `docs/CONTRACTS.md` ("Scene conventions"), and
//! hostile input that must give a clear error, never a panic.

mod common;

use std::path::PathBuf;

use trirad::brdf::max_glossy_albedo;
use trirad::scene::{load_path, load_slice, samples, Scene, SceneError};

// ------------------------------------------------------------------------------------------
// Building small glTF documents
// ------------------------------------------------------------------------------------------

fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ABC[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Positions (float VEC3) followed by indices (u32).
fn buffer(positions: &[[f32; 3]], indices: &[u32]) -> Vec<u8> {
    let mut out: Vec<u8> = positions.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    out.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    out
}

fn data_uri(bytes: &[u8]) -> String {
    format!("data:application/octet-stream;base64,{}", base64(bytes))
}

/// What varies between test documents; everything else is one mesh of one primitive.
struct Doc {
    positions: Vec<[f32; 3]>,
    indices: Vec<u32>,
    mode: u32,
    materials: String,
    nodes: String,
    /// The buffer's uri; `None` for a data URI of the geometry.
    uri: Option<String>,
    /// Extra top-level members, with a leading comma.
    extra: String,
}

/// The unit square in the xz plane facing +y, as the two triangles (0,1,2), (0,2,3).
fn square() -> Doc {
    Doc {
        positions: vec![[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
        indices: vec![0, 1, 2, 0, 2, 3],
        mode: 4,
        materials: material(
            r#""baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicFactor": 0, "roughnessFactor": 1"#,
            "",
        ),
        nodes: r#"[{"name": "floor node", "mesh": 0}]"#.into(),
        uri: None,
        extra: String::new(),
    }
}

/// A one-material array with the given pbrMetallicRoughness members and material members.
fn material(pbr: &str, rest: &str) -> String {
    let rest = if rest.is_empty() { String::new() } else { format!(", {rest}") };
    format!(r#"[{{"name": "paint", "pbrMetallicRoughness": {{{pbr}}}{rest}}}]"#)
}

impl Doc {
    fn json(&self) -> String {
        let bytes = buffer(&self.positions, &self.indices);
        let pos_len = 12 * self.positions.len();
        let uri = self.uri.clone().unwrap_or_else(|| data_uri(&bytes));
        // POSITION needs min and max; JSON has no NaN, so non-finite values are left out.
        let finite = |k: usize| self.positions.iter().map(move |p| p[k]).filter(|v| v.is_finite());
        let lo: Vec<f32> = (0..3).map(|k| finite(k).fold(0.0, f32::min)).collect();
        let hi: Vec<f32> = (0..3).map(|k| finite(k).fold(0.0, f32::max)).collect();
        format!(
            r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}],
            "nodes": {nodes},
            "meshes": [{{"name": "floor", "primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1,
                "material": 0, "mode": {mode}}}]}}],
            "materials": {materials},
            "accessors": [
                {{"bufferView": 0, "componentType": 5126, "count": {np}, "type": "VEC3", "min": {lo:?}, "max": {hi:?}}},
                {{"bufferView": 1, "componentType": 5125, "count": {ni}, "type": "SCALAR"}}],
            "bufferViews": [
                {{"buffer": 0, "byteOffset": 0, "byteLength": {pos_len}}},
                {{"buffer": 0, "byteOffset": {pos_len}, "byteLength": {idx_len}}}],
            "buffers": [{{"byteLength": {total}, "uri": "{uri}"}}]{extra}}}"#,
            nodes = self.nodes,
            mode = self.mode,
            materials = self.materials,
            np = self.positions.len(),
            ni = self.indices.len(),
            idx_len = 4 * self.indices.len(),
            total = bytes.len(),
            extra = self.extra,
            lo = lo,
            hi = hi,
        )
    }

    fn load(&self) -> Result<Scene, SceneError> {
        load_slice(self.json().as_bytes())
    }

    fn error(&self) -> String {
        match self.load() {
            Ok(_) => panic!("expected an error for {}", self.json()),
            Err(e) => e.to_string(),
        }
    }
}

fn assert_mentions(message: &str, words: &[&str]) {
    for w in words {
        assert!(message.contains(w), "message {message:?} should mention {w:?}");
    }
}

/// A fresh folder under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("trirad-import-{tag}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

// ------------------------------------------------------------------------------------------
// Sample scenes
// ------------------------------------------------------------------------------------------

fn sample(name: &str) -> Scene {
    let bytes = samples::get(name).unwrap_or_else(|| panic!("no sample {name}"));
    load_slice(bytes).unwrap_or_else(|e| panic!("sample {name}: {e}"))
}

#[test]
fn every_sample_loads_with_merged_quads_an_emitter_a_camera_and_no_warnings() {
    let expected = [
        ("cornell", 16),
        ("fig9-alpha25", 2),
        ("fig9-alpha100", 2),
        ("fig9-alpha500", 2),
        ("fig6-parallel", 2),
        ("fig6-perpendicular", 2),
        ("fig6-oriented", 2),
        ("cube-slabs", 27),
    ];
    assert_eq!(samples::names(), expected.iter().map(|(n, _)| *n).collect::<Vec<_>>());
    for (name, polygons) in expected {
        let scene = sample(name);
        assert_eq!(scene.polygons.len(), polygons, "{name}: polygon count");
        assert!(scene.polygons.iter().all(|p| !p.is_triangle()), "{name}: every face is one quad");
        assert!(scene.has_emitter(), "{name}: has an emitter");
        assert_eq!(scene.degenerate_dropped, 0, "{name}");
        assert!(scene.warnings.is_empty(), "{name}: warnings {:?}", scene.warnings);
    }
    assert!(samples::get("no-such-scene").is_none());
}

#[test]
fn cornell_box_is_lambertian_and_seen_from_the_open_front() {
    let scene = sample("cornell");
    assert_eq!(scene.materials.iter().filter(|m| m.is_glossy()).count(), 0);
    let (lo, hi) = scene.bounds();
    let c = &scene.camera;
    assert!(c.position.z > hi.z, "camera outside the open front");
    let centre = 0.5 * (lo + hi);
    assert!(c.forward.dot((centre - c.position).normalize()) > 0.95, "camera looks into the box");
    // The walls face inwards: every wall normal points towards the box centre.
    for p in &scene.polygons {
        assert!(p.normal.dot(centre - p.centroid()) > 0.0 || p.node_name.contains("box"), "{}", p.node_name);
    }
    let lamp = scene.polygons.iter().find(|p| !p.emission.is_black()).unwrap();
    assert!(lamp.normal.y < -0.99, "the lamp faces down");
}

#[test]
fn fig9_scenes_have_a_glossy_reflector_of_their_exponent() {
    for alpha in [25.0, 100.0, 500.0] {
        let scene = sample(&format!("fig9-alpha{alpha}"));
        let glossy: Vec<_> = scene.materials.iter().filter(|m| m.is_glossy()).collect();
        assert_eq!(glossy.len(), 1);
        assert_eq!(glossy[0].exponent, alpha);
        assert!((glossy[0].specular.r - 0.5).abs() < 1e-6, "not scaled for energy");
        assert!((glossy[0].theta_bound - 85f32.to_radians()).abs() < 1e-6);
        // The lamp stands perpendicular to the reflector.
        let lamp = scene.polygons.iter().find(|p| !p.emission.is_black()).unwrap();
        let reflector = scene.polygons.iter().find(|p| p.emission.is_black()).unwrap();
        assert!(lamp.normal.dot(reflector.normal).abs() < 1e-6);
    }
}

#[test]
fn fig6_pairs_have_one_emitter_and_one_glossy_patch() {
    for kind in ["parallel", "perpendicular", "oriented"] {
        let scene = sample(&format!("fig6-{kind}"));
        let areas: Vec<f32> = scene.polygons.iter().map(|p| p.area).collect();
        assert!(areas.iter().all(|a| (a - 1.0).abs() < 1e-5), "{kind}: unit squares, {areas:?}");
        assert_eq!(scene.polygons.iter().filter(|p| !p.emission.is_black()).count(), 1);
        assert_eq!(scene.polygons.iter().filter(|p| scene.material_of(p).is_glossy()).count(), 1);
    }
}

#[test]
fn cube_slabs_room_has_glossy_cube_top_and_slab_faces_and_an_inside_camera() {
    let scene = sample("cube-slabs");
    let glossy = scene.polygons.iter().filter(|p| scene.material_of(p).is_glossy()).count();
    assert_eq!(glossy, 1 + 3 * 2);
    let (lo, hi) = scene.bounds();
    let eye = scene.camera.position;
    assert!(eye.cmpgt(lo).all() && eye.cmplt(hi).all(), "camera inside the room");
}

// ------------------------------------------------------------------------------------------
// Conventions
// ------------------------------------------------------------------------------------------

#[test]
fn two_triangles_of_a_square_merge_into_one_counter_clockwise_quad() {
    let scene = square().load().unwrap();
    assert_eq!(scene.polygons.len(), 1);
    let p = &scene.polygons[0];
    assert_eq!(p.corner_count, 4);
    assert!((p.normal - glam::Vec3::Y).length() < 1e-6);
    assert!((p.area - 1.0).abs() < 1e-6);
    assert_eq!(p.node_name, "floor node");
    // Counter-clockwise seen from the front: each corner turns left about the normal.
    let v = p.corners();
    for k in 0..4 {
        let turn = (v[(k + 1) % 4] - v[k]).cross(v[(k + 2) % 4] - v[(k + 1) % 4]);
        assert!(turn.dot(p.normal) > 0.0);
    }
}

#[test]
fn strip_pattern_merges_and_fan_merges() {
    // (0,1,2), (2,1,3): a strip of four vertices.
    let mut doc = square();
    doc.positions = vec![[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0]];
    doc.indices = vec![0, 1, 2, 3];
    doc.mode = 5;
    let scene = doc.load().unwrap();
    assert_eq!(scene.polygons.len(), 1);
    assert!((scene.polygons[0].normal - glam::Vec3::Y).length() < 1e-6);
    let mut fan = square();
    fan.indices = vec![0, 1, 2, 3];
    fan.mode = 6;
    let scene = fan.load().unwrap();
    assert_eq!(scene.polygons.len(), 1);
    assert_eq!(scene.polygons[0].corner_count, 4);
}

#[test]
fn non_convex_or_non_coplanar_pairs_stay_triangles() {
    let mut doc = square();
    doc.positions[2] = [0.2, 0.0, 0.2]; // a dart: reflex corner
    assert_eq!(doc.load().unwrap().polygons.len(), 2);
    let mut doc = square();
    doc.positions[3] = [1.0, 0.3, 0.0]; // folded
    assert_eq!(doc.load().unwrap().polygons.len(), 2);
}

#[test]
fn degenerate_triangles_are_dropped_and_counted() {
    let mut doc = square();
    doc.positions.push([2.0, 0.0, 2.0]);
    doc.indices.extend([4, 4, 4]);
    let scene = doc.load().unwrap();
    assert_eq!(scene.polygons.len(), 1);
    assert_eq!(scene.degenerate_dropped, 1);
}

#[test]
fn points_and_lines_are_skipped_with_a_warning() {
    let mut doc = square();
    doc.mode = 1;
    assert!(matches!(doc.load(), Err(SceneError::Empty)));
    let mut doc = square();
    doc.nodes = r#"[{"mesh": 0, "children": [1]}, {"mesh": 1}]"#.into();
    doc.extra = r#", "extensionsUsed": []"#.into();
    let json = doc.json().replacen(
        r#""meshes": ["#,
        r#""meshes": [{"name": "wire", "primitives": [{"attributes": {"POSITION": 0}, "mode": 1}]}, "#,
        1,
    );
    // The new mesh is mesh 0 now; the node tree refers to it and to the square (mesh 1).
    let scene = load_slice(json.as_bytes()).unwrap();
    assert_eq!(scene.polygons.len(), 1);
    assert!(
        scene.warnings.iter().any(|w| w.contains("wire") && w.contains("skipped")),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn mirroring_transform_keeps_the_front_face_up() {
    let mut doc = square();
    doc.nodes = r#"[{"mesh": 0, "scale": [-1, 1, 1]}]"#.into();
    let p = &doc.load().unwrap().polygons[0];
    assert!((p.normal - glam::Vec3::Y).length() < 1e-6, "normal {:?}", p.normal);
}

#[test]
fn node_transforms_compose_down_the_tree() {
    let mut doc = square();
    doc.nodes =
        r#"[{"translation": [10, 0, 0], "children": [1]}, {"mesh": 0, "translation": [0, 5, 0]}]"#.into();
    let scene = doc.load().unwrap();
    // Eight of its sizes from the origin, the square is moved there: `origin` says by how much.
    let c = scene.polygons[0].centroid().as_dvec3() + scene.origin;
    assert!((c - glam::DVec3::new(10.5, 5.0, 0.5)).length() < 1e-5, "{c:?}");
}

#[test]
fn double_sided_material_gives_a_back_twin_that_does_not_emit() {
    let mut doc = square();
    doc.materials = material(r#""metallicFactor": 0"#, r#""doubleSided": true, "emissiveFactor": [1, 1, 1]"#);
    let scene = doc.load().unwrap();
    assert_eq!(scene.polygons.len(), 2);
    let (front, back) = (&scene.polygons[0], &scene.polygons[1]);
    assert!((front.normal + back.normal).length() < 1e-6);
    assert_eq!(front.material, back.material);
    assert!(!front.emission.is_black() && back.emission.is_black());
    assert!((back.area - 1.0).abs() < 1e-6);
}

#[test]
fn emission_is_factor_times_strength() {
    let mut doc = square();
    doc.materials = material(
        r#""metallicFactor": 0"#,
        r#""emissiveFactor": [1, 0.5, 0.25], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 8}}"#,
    );
    let e = doc.load().unwrap().polygons[0].emission;
    assert_eq!(e.to_array(), [8.0, 4.0, 2.0]);
}

#[test]
fn camera_is_taken_from_its_node_and_absent_camera_gives_default_view() {
    let mut doc = square();
    doc.nodes = r#"[{"mesh": 0, "children": [1]}, {"camera": 0, "translation": [0.5, 1, 3]}]"#.into();
    doc.extra =
        r#", "cameras": [{"type": "perspective", "perspective": {"yfov": 0.7, "znear": 0.1}}]"#.into();
    let scene = doc.load().unwrap();
    assert!((scene.camera.position - glam::Vec3::new(0.5, 1.0, 3.0)).length() < 1e-6);
    assert!((scene.camera.forward - glam::Vec3::NEG_Z).length() < 1e-6);
    assert!((scene.camera.up - glam::Vec3::Y).length() < 1e-6);
    assert!((scene.camera.yfov - 0.7).abs() < 1e-6);
    assert!(!scene.warnings.iter().any(|w| w.contains("camera")));

    let scene = square().load().unwrap();
    assert!(scene
        .warnings
        .iter()
        .any(|w| w == "no camera in the scene: default view of the bounding box used"));
    assert!(scene.camera.position.z > 1.0 && scene.camera.forward.z < -0.99);
    assert!(scene.warnings.iter().any(|w| w.contains("no emitter")));
}

#[test]
fn lambertian_explicit_glossy_and_derived_materials() {
    let scene = square().load().unwrap();
    let m = &scene.materials[0];
    assert_eq!(m.name, "paint");
    assert!(!m.is_glossy() && m.diffuse.r == 0.5);

    let mut doc = square();
    doc.materials = material(
        r#""baseColorFactor": [0.4, 0.4, 0.4, 1]"#,
        r#""extras": {"glossy": {"exponent": 200, "specular": [0.3, 0.4, 0.5], "theta_bound_deg": 80}}"#,
    );
    let scene = doc.load().unwrap();
    let m = &scene.materials[0];
    assert_eq!(m.exponent, 200.0);
    assert_eq!(m.specular.to_array(), [0.3, 0.4, 0.5]);
    // Default diffuse is baseColor * (1 - metallic), and glTF's default metallic is 1.
    assert_eq!(m.diffuse.to_array(), [0.0, 0.0, 0.0]);
    assert!((m.theta_bound - 80f32.to_radians()).abs() < 1e-6);

    // Derived: roughness 0.5 gives a = 0.25, α = 2/a² - 2 = 30.
    let mut doc = square();
    doc.materials =
        material(r#""baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicFactor": 0, "roughnessFactor": 0.5"#, "");
    let m = doc.load().unwrap().materials[0].clone();
    assert!((m.exponent - 30.0).abs() < 1e-3);
    assert!((m.specular.r - 0.04).abs() < 1e-6 && (m.diffuse.r - 0.5).abs() < 1e-6);

    // glTF's default material (metallic 1, roughness 1): a broad lobe, modelled as Lambertian.
    let json = square().json().replace(r#""material": 0, "#, "");
    let scene = load_slice(json.as_bytes()).unwrap();
    assert!(!scene.materials[0].is_glossy());
    assert_eq!(scene.materials[0].diffuse.r, 1.0);
    assert!(scene.warnings.iter().any(|w| w.contains("default material") && w.contains("Lambertian")));
}

#[test]
fn energy_scaling_warns_and_caps_albedo_for_a_broad_bright_lobe() {
    let mut doc = square();
    doc.materials = material(
        r#""metallicFactor": 0"#,
        r#""extras": {"glossy": {"exponent": 1, "specular": [0.9, 0.9, 0.9], "diffuse": [0.05, 0.05, 0.05]}}"#,
    );
    let scene = doc.load().unwrap();
    let m = &scene.materials[0];
    let peak = m.diffuse.r + m.specular.r * max_glossy_albedo(m.exponent, m.theta_bound);
    // The scale is chosen to make the peak exactly 1; float rounding only.
    assert!((peak - 1.0).abs() < 1e-4, "peak {peak}");
    assert!(
        scene.warnings.iter().any(|w| w.contains("paint") && w.contains("scaled")),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn a_texture_that_cannot_be_had_is_a_warning() {
    let mut doc = square();
    doc.materials = material(r#""baseColorTexture": {"index": 0}, "metallicFactor": 0"#, "");
    doc.extra = r#", "textures": [{"source": 0}], "images": [{"uri": "wood.png"}]"#.into();
    let scene = doc.load().unwrap();
    assert!(scene.warnings.iter().any(|w| w.contains("texture ignored")), "{:?}", scene.warnings);
}

#[test]
fn side_buffer_inside_the_scene_folder_loads_by_path() {
    let dir = TempDir::new("side");
    let doc = square();
    std::fs::write(dir.0.join("mesh data.bin"), buffer(&doc.positions, &doc.indices)).unwrap();
    let json = Doc { uri: Some("mesh%20data.bin".into()), ..square() }.json();
    std::fs::write(dir.0.join("scene.gltf"), json.as_bytes()).unwrap();
    assert_eq!(load_path(&dir.0.join("scene.gltf")).unwrap().polygons.len(), 1);
    // The same document as an upload must not read the file.
    let e = load_slice(json.as_bytes()).unwrap_err().to_string();
    assert_mentions(&e, &["mesh%20data.bin", "self-contained"]);
}

// ------------------------------------------------------------------------------------------
// Hostile input: each an error naming the problem, never a panic
// ------------------------------------------------------------------------------------------

#[test]
fn truncated_json_is_a_format_error() {
    let bytes = samples::get("cornell").unwrap();
    let e = load_slice(&bytes[..bytes.len() / 2]).unwrap_err();
    assert!(matches!(e, SceneError::Format(_)), "{e}");
    assert!(load_slice(b"").is_err());
}

#[test]
fn non_json_bytes_are_a_format_error() {
    let e = load_slice(b"\x89PNG\r\n\x1a\n not a scene").unwrap_err();
    assert!(matches!(e, SceneError::Format(_)), "{e}");
}

#[test]
fn glb_with_short_or_wrong_header_is_an_error() {
    let cases: [&[u8]; 6] = [
        b"glTF",
        // Declares 4 bytes, less than the header itself (found by fuzz/: an overflow).
        b"glTF\x02\x00\x00\x00\x04\x00\x00\x00\x00\x00\x00\x00JSON{}\x00\x00",
        b"glTF\x02\x00\x00\x00",
        b"glTF\x02\x00\x00\x00\x00\x10\x00\x00", // claims 4096 bytes
        b"glTF\x01\x00\x00\x00\x14\x00\x00\x00\x00\x00\x00\x00JSON", // version 1
        b"glTF\x02\x00\x00\x00\x18\x00\x00\x00\xff\xff\xff\xffJSON{}\x00\x00", // chunk longer than file
    ];
    for bytes in cases {
        let e = load_slice(bytes).unwrap_err();
        assert!(matches!(e, SceneError::Format(_)), "{bytes:?}: {e}");
    }
}

#[test]
fn index_past_the_vertex_count_names_mesh_primitive_and_index() {
    let mut doc = square();
    doc.indices[4] = 4_000_000_000;
    assert_mentions(&doc.error(), &["mesh \"floor\", primitive 0", "index 4000000000 past 4 vertices"]);
}

#[test]
fn nan_position_names_the_mesh() {
    let mut doc = square();
    doc.positions[2][1] = f32::NAN;
    assert_mentions(&doc.error(), &["mesh \"floor\"", "non-finite"]);
    let mut doc = square();
    doc.positions[1][0] = f32::INFINITY;
    assert_mentions(&doc.error(), &["mesh \"floor\"", "non-finite"]);
}

#[test]
fn node_cycle_is_an_error() {
    let mut doc = square();
    doc.nodes = r#"[{"name": "a", "mesh": 0, "children": [1]}, {"name": "b", "children": [0]}]"#.into();
    assert_mentions(&doc.error(), &["cycle", "node \"a\""]);
}

#[test]
fn node_tree_too_deep_is_an_error() {
    let mut doc = square();
    let nodes: Vec<String> = (0..100).map(|i| format!(r#"{{"mesh": 0, "children": [{}]}}"#, i + 1)).collect();
    doc.nodes = format!("[{}, {{\"mesh\": 0}}]", nodes.join(", "));
    assert_mentions(&doc.error(), &["deeper than 64"]);
}

#[test]
fn reflectance_above_one_names_the_material() {
    let mut doc = square();
    doc.materials = material(r#""baseColorFactor": [1.5, 0.5, 0.5, 1], "metallicFactor": 0"#, "");
    assert_mentions(&doc.error(), &["material \"paint\"", "baseColorFactor"]);
    let mut doc = square();
    doc.materials = material("", r#""extras": {"glossy": {"exponent": 10, "specular": [0.5, 1.2, 0.5]}}"#);
    assert_mentions(&doc.error(), &["material \"paint\"", "specular"]);
}

#[test]
fn bad_glossy_exponent_names_the_material() {
    for bad in ["-1", "2e6", "\"sharp\""] {
        let mut doc = square();
        doc.materials = material(
            "",
            &format!(r#""extras": {{"glossy": {{"exponent": {bad}, "specular": [0.5, 0.5, 0.5]}}}}"#),
        );
        assert_mentions(&doc.error(), &["material \"paint\"", "exponent"]);
    }
}

#[test]
fn negative_emission_names_the_material() {
    let mut doc = square();
    doc.materials = material(r#""metallicFactor": 0"#, r#""emissiveFactor": [-1, 0, 0]"#);
    assert_mentions(&doc.error(), &["material \"paint\"", "emission"]);
    let mut doc = square();
    doc.materials = material(
        r#""metallicFactor": 0"#,
        r#""emissiveFactor": [1, 1, 1], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": -5}}"#,
    );
    assert_mentions(&doc.error(), &["material \"paint\"", "emission"]);
}

#[test]
fn buffer_uri_leaving_the_scene_folder_is_refused() {
    let dir = TempDir::new("escape");
    let inner = dir.0.join("scene");
    std::fs::create_dir_all(&inner).unwrap();
    let doc = square();
    std::fs::write(dir.0.join("secret.bin"), buffer(&doc.positions, &doc.indices)).unwrap();
    for (uri, word) in [
        ("../secret.bin", ".."),
        ("sub/../../secret.bin", ".."),
        ("%2e%2e/secret.bin", ".."),
        ("/etc/passwd", "absolute"),
        ("file:///etc/passwd", "file:"),
        ("https://example.com/x.bin", "scheme"),
    ] {
        let json = Doc { uri: Some(uri.into()), ..square() }.json();
        std::fs::write(inner.join("scene.gltf"), json).unwrap();
        let e = load_path(&inner.join("scene.gltf")).unwrap_err().to_string();
        assert_mentions(&e, &["buffer 0", uri, word]);
    }
}

#[test]
fn missing_external_buffer_names_the_buffer_and_file() {
    let dir = TempDir::new("missing");
    let json = Doc { uri: Some("missing.bin".into()), ..square() }.json();
    std::fs::write(dir.0.join("scene.gltf"), json).unwrap();
    let e = load_path(&dir.0.join("scene.gltf")).unwrap_err().to_string();
    assert_mentions(&e, &["buffer 0", "missing.bin"]);
    let e = load_path(&dir.0.join("no-such-scene.gltf")).unwrap_err();
    assert!(matches!(e, SceneError::Io { .. }), "{e}");
}

#[test]
fn accessor_larger_than_its_buffer_is_an_error() {
    let json =
        square().json().replace(r#""count": 4, "type": "VEC3""#, r#""count": 400000000, "type": "VEC3""#);
    let e = load_slice(json.as_bytes()).unwrap_err().to_string();
    assert_mentions(&e, &["mesh \"floor\", primitive 0"]);
    let short = square().json().replace(r#""byteLength": 72, "uri""#, r#""byteLength": 7200000000, "uri""#);
    assert!(load_slice(short.as_bytes()).is_err());
}

#[test]
fn no_geometry_is_empty() {
    let json = r#"{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"name": "lonely"}]}"#;
    assert!(matches!(load_slice(json.as_bytes()), Err(SceneError::Empty)));
    let json = r#"{"asset": {"version": "2.0"}}"#;
    assert!(matches!(load_slice(json.as_bytes()), Err(SceneError::Empty)));
}

// ------------------------------------------------------------------------------------------
// GLB, textures and limits
// ------------------------------------------------------------------------------------------

#[test]
fn glb_with_a_binary_chunk_loads() {
    let doc = square();
    let bin = buffer(&doc.positions, &doc.indices);
    let json = doc.json();
    let at = json.find(r#", "uri""#).unwrap();
    let end = at + json[at..].find('}').unwrap();
    let json = format!("{}{}", &json[..at], &json[end..]);
    let scene = load_slice(&common::glb(json.as_bytes(), &bin)).unwrap();
    assert_eq!(scene.polygons.len(), 1);
    // A GLB whose JSON wants the binary chunk but has none.
    let no_bin = common::glb(json.as_bytes(), &[]);
    let mut short = no_bin[..no_bin.len() - 8].to_vec();
    let len = short.len() as u32;
    short[8..12].copy_from_slice(&len.to_le_bytes());
    assert!(load_slice(&short).is_err());
}

#[test]
fn base_colour_texture_mean_multiplies_the_factor() {
    // Two white and two black sRGB pixels: linear mean 0.5.
    let img = image::RgbImage::from_fn(2, 2, |x, _| {
        if x == 0 {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb([0, 0, 0])
        }
    });
    let png = common::png(image::DynamicImage::ImageRgb8(img));
    let mut doc = square();
    doc.materials = material(
        r#""baseColorFactor": [0.8, 0.4, 1, 1], "baseColorTexture": {"index": 0}, "metallicFactor": 0"#,
        "",
    );
    doc.extra = format!(
        r#", "textures": [{{"source": 0}}], "images": [{{"uri": "data:image/png;base64,{}"}}]"#,
        base64(&png)
    );
    let scene = doc.load().unwrap();
    let d = scene.materials[0].diffuse.to_array();
    assert!((d[0] - 0.4).abs() < 1e-6 && (d[1] - 0.2).abs() < 1e-6 && (d[2] - 0.5).abs() < 1e-6, "{d:?}");
    assert!(scene.warnings.iter().all(|w| !w.contains("texture ignored")), "{:?}", scene.warnings);
    // The square has no TEXCOORD_0: the mean stands, and the stats say so.
    assert!(
        scene.warnings.iter().any(|w| w.contains("texture coordinates are missing")),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn a_corrupt_embedded_texture_is_a_warning() {
    let mut doc = square();
    doc.materials = material(r#""baseColorTexture": {"index": 0}, "metallicFactor": 0"#, "");
    doc.extra =
        r#", "textures": [{"source": 0}], "images": [{"uri": "data:image/png;base64,iVBORw0KGgoAAAA"}]"#
            .into();
    let scene = doc.load().unwrap();
    assert!(scene.warnings.iter().any(|w| w.contains("texture ignored")), "{:?}", scene.warnings);
}

#[cfg(unix)]
#[test]
fn symbolic_link_out_of_the_scene_folder_is_refused() {
    let dir = TempDir::new("symlink");
    let inner = dir.0.join("scene");
    std::fs::create_dir_all(&inner).unwrap();
    let doc = square();
    std::fs::write(dir.0.join("secret.bin"), buffer(&doc.positions, &doc.indices)).unwrap();
    std::os::unix::fs::symlink(dir.0.join("secret.bin"), inner.join("link.bin")).unwrap();
    let json = Doc { uri: Some("link.bin".into()), ..square() }.json();
    std::fs::write(inner.join("scene.gltf"), json).unwrap();
    let e = load_path(&inner.join("scene.gltf")).unwrap_err().to_string();
    assert_mentions(&e, &["link.bin", "outside"]);
}

#[test]
fn a_folder_is_not_a_scene_file() {
    let dir = TempDir::new("folder");
    let e = load_path(&dir.0).unwrap_err();
    assert!(matches!(e, SceneError::Io { .. }), "{e}");
}

#[test]
fn a_huge_viewless_accessor_is_too_large_before_anything_is_allocated() {
    // A sparse accessor without a buffer view reads as zeros: a few bytes could ask for gigabytes.
    let json = square().json().replace(
        r#"{"bufferView": 0, "componentType": 5126, "count": 4,"#,
        r#"{"componentType": 5126, "count": 1000000000, "sparse": {"count": 1,
            "indices": {"bufferView": 1, "componentType": 5125}, "values": {"bufferView": 0}},"#,
    );
    let e = load_slice(json.as_bytes()).unwrap_err();
    assert!(matches!(e, SceneError::TooLarge(_)), "{e}");
}

#[test]
fn more_triangles_than_the_limit_is_too_large() {
    let n = 3 * (trirad::scene::gltf_import::MAX_TRIANGLES + 1);
    let json = square()
        .json()
        .replace(
            r#"{"bufferView": 0, "componentType": 5126, "count": 4,"#,
            &format!(
                r#"{{"componentType": 5126, "count": {n}, "sparse": {{"count": 1,
                "indices": {{"bufferView": 1, "componentType": 5125}}, "values": {{"bufferView": 0}}}},"#
            ),
        )
        .replace(r#""indices": 1,"#, "");
    let e = load_slice(json.as_bytes()).unwrap_err();
    assert!(matches!(e, SceneError::TooLarge(_)), "{e}");
    assert_mentions(&e.to_string(), &["mesh \"floor\", primitive 0", "triangles"]);
}

/// A scene far from the origin renders as it does at the origin: the importer moves it there
/// before its transforms leave double precision. The Cornell box under a root node 10^6 m off
/// came out 23% off (mean 0.95) with its corners rounded at f32, 10^7 m off 75%.
#[test]
fn a_scene_a_million_metres_from_the_origin_renders_as_at_the_origin() {
    use trirad::pipeline::{render_scene, RenderSettings};
    use trirad::render::relative_rmse;
    use trirad::solver::{Quality, Silent};
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell.gltf");
    let far =
        load_slice(common::cornell_gltf_moved([1e6, 0.0, -1e6]).as_bytes()).expect("the moved box imports");
    let near = load_path(&path).expect("the box imports");
    let settings = RenderSettings {
        width: 48,
        height: 48,
        params: Quality::Draft.params(),
        ..RenderSettings::default()
    };
    let a = render_scene(&near, &settings, &Silent).expect("the box renders");
    let b = render_scene(&far, &settings, &Silent).expect("the moved box renders");
    let err = relative_rmse(&b.image, &a.image);
    assert!(err < 1e-3, "10^6 m off the box differs by {err}");
}

#[test]
fn a_file_that_is_not_gltf_says_what_it_looks_like() {
    let message = |bytes: &[u8]| load_slice(bytes).err().map(|e| e.to_string()).unwrap_or_default();
    let png = message(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR");
    assert_mentions(&png, &["not a glTF", "GLB", "PNG"]);
    assert_mentions(&message(b"   \n"), &["not a glTF", "empty"]);
    assert_mentions(&message(b"[1, 2, 3]"), &["not a glTF", "{"]);
    // A byte-order mark before the JSON object is still JSON, and reaches the glTF parser.
    let bom = message(b"\xEF\xBB\xBF{\"asset\": {\"version\": \"2.0\"}}");
    assert!(!bom.contains("not a glTF"), "{bom}");
}
