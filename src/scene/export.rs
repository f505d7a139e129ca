//! A scene written back as a binary glTF file, in the conventions the importer reads
//! (`docs/CONTRACTS.md`, "Scene conventions"):
//! one mesh primitive per material and emission, Lambertian materials as metallic 0 and
//! roughness 1, glossy ones with `extras.glossy`, emission as `emissiveFactor` times
//! `KHR_materials_emissive_strength`, and the camera as a node. The scale benchmark's rooms can
//! so be uploaded to the service or path-traced from a file.

use std::collections::BTreeMap;

use serde_json::{json, Value};

use super::Scene;
use crate::rgb::Rgb;

/// The scene as the bytes of a `.glb` file.
pub fn to_glb(scene: &Scene) -> Vec<u8> {
    // Polygons grouped by material and emission (emission is per polygon here, per material
    // in glTF), in a fixed order.
    let mut groups: BTreeMap<(u32, [u32; 3]), Vec<usize>> = BTreeMap::new();
    for (i, p) in scene.polygons.iter().enumerate() {
        let e = p.emission.to_array().map(f32::to_bits);
        groups.entry((p.material.0, e)).or_default().push(i);
    }
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut materials, mut primitives) = (vec![], vec![], vec![], vec![]);
    for ((material, emission), polys) in &groups {
        let m = &scene.materials[*material as usize];
        let emission = Rgb::from_array(emission.map(f32::from_bits));
        let mut positions: Vec<f32> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for &i in polys {
            let p = &scene.polygons[i];
            let base = (positions.len() / 3) as u32;
            for c in p.corners() {
                positions.extend_from_slice(&c.to_array());
                for k in 0..3 {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            indices.extend_from_slice(&[base, base + 1, base + 2]);
            if p.corner_count == 4 {
                indices.extend_from_slice(&[base, base + 2, base + 3]);
            }
        }
        let mut push = |bytes: &[u8]| {
            let offset = bin.len();
            bin.extend_from_slice(bytes);
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()}));
            views.len() - 1
        };
        let pv = push(&positions.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>());
        let iv = push(&indices.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>());
        accessors.push(json!({"bufferView": pv, "componentType": 5126, "count": positions.len() / 3,
                              "type": "VEC3", "min": lo, "max": hi}));
        accessors
            .push(json!({"bufferView": iv, "componentType": 5125, "count": indices.len(), "type": "SCALAR"}));
        let mut mat = json!({
            "name": m.name,
            "pbrMetallicRoughness": {"baseColorFactor": [m.diffuse.r, m.diffuse.g, m.diffuse.b, 1.0],
                                     "metallicFactor": 0.0, "roughnessFactor": 1.0},
        });
        if m.is_glossy() {
            mat["extras"] = json!({"glossy": {
                "exponent": m.exponent,
                "specular": m.specular.to_array(),
                "diffuse": m.diffuse.to_array(),
                "theta_bound_deg": m.theta_bound.to_degrees(),
            }});
        }
        let strength = emission.max_channel();
        if strength > 0.0 {
            mat["emissiveFactor"] = json!((emission / strength).to_array());
            if strength != 1.0 {
                mat["extensions"] =
                    json!({"KHR_materials_emissive_strength": {"emissiveStrength": strength}});
            }
        }
        materials.push(mat);
        primitives.push(json!({"attributes": {"POSITION": accessors.len() - 2},
                               "indices": accessors.len() - 1, "material": materials.len() - 1}));
    }
    let cam = &scene.camera;
    let (r, u, b) = (cam.right(), cam.up, -cam.forward);
    let p = cam.position;
    let matrix: Vec<f32> =
        vec![r.x, r.y, r.z, 0.0, u.x, u.y, u.z, 0.0, b.x, b.y, b.z, 0.0, p.x, p.y, p.z, 1.0];
    let doc = json!({
        "asset": {"version": "2.0", "generator": "trirad"},
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0, "name": "scene"}, {"camera": 0, "matrix": matrix}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": cam.yfov, "aspectRatio": 1.0, "znear": 1e-3}}],
        "meshes": [{"primitives": primitives}],
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    glb(&doc, &bin)
}

fn glb(doc: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(doc).unwrap_or_default();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exported_scene_imports_to_the_same_polygons_materials_and_camera() {
        let scene = crate::bench::scale::scale_scene(1_000);
        let back = crate::scene::load_slice(&to_glb(&scene)).expect("the export imports");
        // Quads go out as triangle pairs and merge back; coplanar fan triangles may merge too.
        assert!(back.polygons.len() <= scene.polygons.len() && back.degenerate_dropped == 0);
        let area = |s: &Scene| s.polygons.iter().map(|p| f64::from(p.area)).sum::<f64>();
        assert!((area(&back) - area(&scene)).abs() < 1e-4 * area(&scene));
        let emitted =
            |s: &Scene| s.polygons.iter().map(|p| f64::from(p.emission.max_channel() * p.area)).sum::<f64>();
        assert!((emitted(&back) - emitted(&scene)).abs() < 1e-4 * emitted(&scene));
        let glossy = |s: &Scene| {
            s.polygons.iter().filter(|p| s.material_of(p).is_glossy()).map(|p| f64::from(p.area)).sum::<f64>()
        };
        assert!((glossy(&back) - glossy(&scene)).abs() < 1e-4 * glossy(&scene));
        assert!((back.camera.position - scene.camera.position).length() < 1e-4);
        assert!((back.camera.forward - scene.camera.forward).length() < 1e-4);
        assert!((back.camera.yfov - scene.camera.yfov).abs() < 1e-5);
    }
}
