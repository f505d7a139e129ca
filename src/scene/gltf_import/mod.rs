//! glTF 2.0 import (`.gltf` with data URIs or side files, and `.glb`) into a [`Scene`], with the
//! conventions of `docs/CONTRACTS.md` ("Scene conventions").
//!
//! # What is read
//! - Geometry: every triangle primitive (modes 4, 5, 6) of every mesh under the default scene
//!   (or scene 0), with the node transforms applied. Points and lines are skipped with a
//!   warning. Consecutive triangles of one primitive that share an edge and form a coplanar
//!   convex quad become one 4-corner [`Polygon`]; degenerate triangles are dropped and counted.
//!   A mirroring transform (negative determinant) flips the winding so normals stay outward.
//! - Materials: the paper's BRDF from `extras.glossy`, or from the metallic-roughness factors
//!   (see [`load_slice`] for the mapping), with ρs scaled down where the lobe would reflect
//!   more than it receives. The base colour texture contributes, per patch, its mean over
//!   the part of the texture the patch covers (linear RGB); one that cannot be had is a warning.
//! - Emission: `emissiveFactor * KHR_materials_emissive_strength`, front face only. A
//!   `doubleSided` surface gets a back-to-back twin that reflects but does not emit.
//! - Camera: the first node (depth-first, in scene order) with a perspective camera; without
//!   one, a default view of the bounding box.
//! - Lights: `KHR_lights_punctual` point, spot and directional lights at their nodes, in
//!   radiometric units (candela and lux over 683 lm/W; see [`crate::scene::light`]).
//!
//! # What is refused
//! Input is untrusted: every failure is a [`SceneError`] naming the item, never a panic. The
//! gltf crate's parser runs under `catch_unwind`; accessors are bounds-checked against their
//! buffers before anything is allocated from their counts; indices are checked against the
//! vertex count; node cycles, node trees deeper than [`MAX_NODE_DEPTH`], non-finite numbers,
//! reflectances outside [0, 1] and scenes over [`MAX_TRIANGLES`] are errors.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use glam::{DMat4, DVec3, Mat4, Vec2, Vec3};
use rayon::prelude::*;

use super::light::LUMENS_PER_WATT;
use super::{Camera, Light, LightShape, Material, MaterialId, Polygon, Scene, SceneError};
use crate::brdf::max_glossy_albedo;
use crate::rgb::Rgb;

mod accessors;
mod far;
mod files;
mod material;
mod primitives;
mod validate;

use far::far_centre;
use files::read_file;
use primitives::{
    footprint_tint, merge_quad, quad_corner_values, quad_texcoords, read_primitive, LocalPrimitive,
};
use validate::{
    check_glb_header, check_kind, check_position_accessors, check_required_extensions, invalid, label,
    parse_error,
};

use files::{decode_texture, load_buffers};
use material::{conserve_energy, convert_material, MaterialInfo, Textures};

/// Most triangles a scene may have, counting every instance (degenerate ones included).
pub const MAX_TRIANGLES: usize = 2_000_000;
/// Deepest node tree accepted (the root is level 1).
pub const MAX_NODE_DEPTH: usize = 64;
/// Most node instances visited (a node reached along several paths counts each time).
pub const MAX_NODE_INSTANCES: usize = 1_000_000;
/// Most accessor elements read in one import (all accessors together), so that many accessors
/// over one shared buffer cannot multiply the memory a small file asks for.
pub const MAX_ACCESSOR_ELEMENTS: usize = 16 * 1024 * 1024;
/// Largest texture side decoded for the base colour mean.
const MAX_TEXTURE_SIDE: u32 = 4096;
/// Most texture pixels decoded in one import; textures past it are ignored with a warning.
const MAX_TEXTURE_PIXELS: u64 = 64 * 1024 * 1024;
/// Most distinct glossy lobes (exponent, horizon bound) in one scene: each costs a directional
/// albedo quadrature (about 25 ms on one core) for the energy check.
pub const MAX_GLOSSY_LOBES: usize = 512;
/// Most punctual lights a scene may hold (each costs a shadow ray per pixel sample).
pub const MAX_LIGHTS: usize = 256;
/// Largest exponent accepted (`docs/CONTRACTS.md`, "Extremes the solver must survive": exponents
/// from 1 to 10^6).
const MAX_EXPONENT: f32 = 1e6;
/// Derived lobes broader than this exponent are modelled as Lambertian.
const LAMBERTIAN_EXPONENT: f32 = 2.0;
/// Largest exponent a metallic-roughness material maps to (`docs/CONTRACTS.md`, "Materials").
const MAX_DERIVED_EXPONENT: f32 = 1e4;
/// Two triangles merge into a quad only when their unit normals differ by less than this.
const MERGE_NORMAL_TOLERANCE: f32 = 1e-4;

/// Import a `.gltf` or `.glb` file.
///
/// External buffer and image `uri`s resolve inside the file's own folder only: absolute paths,
/// `..` components, `file:` and any other scheme are refused (data URIs are fine).
pub fn load_path(path: &Path) -> Result<Scene, SceneError> {
    let bytes = read_file(path, &path.display().to_string())?;
    let folder = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    import(&bytes, Origin::Folder(folder))
}

/// Import a self-contained glTF (`.glb`, or JSON with data URIs) from memory; any external
/// `uri` is an error (a texture one only a warning), and the filesystem is never touched.
///
/// # Material mapping
/// - `extras.glossy = {"exponent", "specular", "diffuse"?, "theta_bound_deg"?}`: the paper's
///   BRDF as given (`diffuse` defaults to baseColor · (1 − metallic), the bound to 85°).
/// - Otherwise metallic 0 with roughness 1: Lambertian, ρd = baseColor.
/// - Otherwise the derived lobe: a = roughness², α = 2/a² − 2 clamped to [0, 10^4],
///   ρs = 0.04 (1 − metallic) + baseColor · metallic, ρd = baseColor · (1 − metallic). Where
///   α < 2 (roughness above about 0.84, glTF's default material included) the lobe is as
///   broad as a Lambertian one and is modelled as Lambertian with ρd + ρs (at most 1), said in
///   the warnings.
/// - Where `max over θi of (ρd + ρs · albedo(θi))` exceeds 1 in some channel, ρs is scaled by
///   one factor for all channels (keeping its hue) until it does not, said in the warnings.
pub fn load_slice(bytes: &[u8]) -> Result<Scene, SceneError> {
    import(bytes, Origin::Upload)
}

/// Where external `uri`s may come from.
#[derive(Clone, Copy)]
enum Origin<'a> {
    /// Nowhere: the document must be self-contained.
    Upload,
    /// Files inside this folder (and its subfolders).
    Folder(&'a Path),
}

fn import(bytes: &[u8], origin: Origin) -> Result<Scene, SceneError> {
    check_kind(bytes)?;
    check_glb_header(bytes)?;
    let gltf = match catch_unwind(|| gltf::Gltf::from_slice_without_validation(bytes)) {
        Ok(Ok(gltf)) => gltf,
        Ok(Err(e)) => return Err(SceneError::Format(parse_error(e))),
        Err(_) => return Err(SceneError::Format("malformed file (the glTF parser gave up on it)".into())),
    };
    let gltf::Gltf { document, blob } = gltf;
    let root = document.into_json();
    check_required_extensions(&root)?;
    check_position_accessors(&root)?;
    let document = match catch_unwind(AssertUnwindSafe(|| gltf::Document::from_json(root))) {
        Ok(Ok(document)) => document,
        Ok(Err(e)) => return Err(SceneError::Format(parse_error(e))),
        Err(_) => return Err(SceneError::Format("malformed file (the glTF validator gave up on it)".into())),
    };
    // The gltf crate's accessors unwrap internally; the document is validated, but a panic must
    // still never escape to the caller.
    catch_unwind(AssertUnwindSafe(|| Importer::new(&document, blob, origin).and_then(Importer::run)))
        .unwrap_or_else(|_| Err(SceneError::Invalid("malformed file (the importer gave up on it)".into())))
}

struct Importer<'a> {
    doc: &'a gltf::Document,
    buffers: Vec<Vec<u8>>,
    origin: Origin<'a>,
    materials: Vec<Material>,
    material_ids: HashMap<Option<usize>, MaterialInfo>,
    /// Message label of each material, by [`MaterialId`].
    material_labels: Vec<String>,
    /// Copies of materials without the textures a primitive has no coordinates for, by
    /// (material, base texture dropped, emissive texture dropped).
    untextured: HashMap<(u32, bool, bool), MaterialId>,
    textures: Textures,
    /// Accessor elements still allowed (see [`MAX_ACCESSOR_ELEMENTS`]).
    element_budget: usize,
    primitives: HashMap<(usize, usize), Option<LocalPrimitive>>,
    on_path: Vec<bool>,
    instances: usize,
    triangles: usize,
    polygons: Vec<Polygon>,
    camera: Option<Camera>,
    lights: Vec<Light>,
    degenerate_dropped: usize,
    warnings: Vec<String>,
}

impl<'a> Importer<'a> {
    fn new(doc: &'a gltf::Document, blob: Option<Vec<u8>>, origin: Origin<'a>) -> Result<Self, SceneError> {
        Ok(Importer {
            doc,
            buffers: load_buffers(doc, blob, origin)?,
            origin,
            materials: Vec::new(),
            material_ids: HashMap::new(),
            material_labels: Vec::new(),
            untextured: HashMap::new(),
            textures: Textures { decoded: HashMap::new(), pixel_budget: MAX_TEXTURE_PIXELS },
            element_budget: MAX_ACCESSOR_ELEMENTS,
            primitives: HashMap::new(),
            on_path: vec![false; doc.nodes().len()],
            instances: 0,
            triangles: 0,
            polygons: Vec::new(),
            camera: None,
            lights: Vec::new(),
            degenerate_dropped: 0,
            warnings: Vec::new(),
        })
    }

    fn run(mut self) -> Result<Scene, SceneError> {
        let scene = self.doc.default_scene().or_else(|| self.doc.scenes().next()).ok_or(SceneError::Empty)?;
        // A scene far from the origin is moved to it before its transforms leave double precision:
        // at f32 its corners would be rounded to the ulp of its offset.
        let origin = far_centre(&scene).unwrap_or(DVec3::ZERO);
        let root = DMat4::from_translation(-origin);
        for node in scene.nodes() {
            self.visit(&node, root, 1)?;
        }
        if self.polygons.is_empty() {
            return Err(SceneError::Empty);
        }
        self.conserve_energy()?;
        let mut scene = Scene {
            polygons: self.polygons,
            materials: self.materials,
            camera: Camera::look_at(Vec3::Z, Vec3::ZERO, Vec3::Y, 1.0),
            degenerate_dropped: self.degenerate_dropped,
            warnings: self.warnings,
            lights: self.lights,
            origin,
        };
        scene.camera = match self.camera {
            Some(camera) => camera,
            None => {
                scene.warnings.push("no camera in the scene: default view of the bounding box used".into());
                let (lo, hi) = scene.bounds();
                let centre = 0.5 * (lo + hi);
                let yfov = 45f32.to_radians();
                let radius = (0.5 * (hi - lo).length()).max(f32::MIN_POSITIVE);
                Camera::look_at(centre + Vec3::Z * (radius / (0.5 * yfov).sin()), centre, Vec3::Y, yfov)
            }
        };
        if !scene.has_emitter() {
            scene.warnings.push("no emitter: nothing in the scene emits light, so the image is black".into());
        }
        Ok(scene)
    }

    /// The energy check of every glossy material, the distinct lobes' albedos in parallel.
    fn conserve_energy(&mut self) -> Result<(), SceneError> {
        let key = |m: &Material| (m.exponent.to_bits(), m.theta_bound.to_bits());
        let mut lobes: Vec<(u32, u32)> = self.materials.iter().filter(|m| m.is_glossy()).map(key).collect();
        lobes.sort_unstable();
        lobes.dedup();
        if lobes.len() > MAX_GLOSSY_LOBES {
            return Err(SceneError::TooLarge(format!(
                "{} distinct glossy lobes (exponent, horizon bound); at most {MAX_GLOSSY_LOBES}",
                lobes.len()
            )));
        }
        let albedos: HashMap<(u32, u32), f32> = lobes
            .par_iter()
            .map(|&(a, b)| ((a, b), max_glossy_albedo(f32::from_bits(a), f32::from_bits(b))))
            .collect();
        for (m, what) in self.materials.iter_mut().zip(&self.material_labels) {
            if let Some(&albedo) = albedos.get(&key(m)).filter(|_| m.is_glossy()) {
                conserve_energy(m, what, albedo, &mut self.warnings);
            }
        }
        Ok(())
    }

    fn visit(&mut self, node: &gltf::Node<'a>, parent: DMat4, depth: usize) -> Result<(), SceneError> {
        let what = label("node", node.index(), node.name());
        if self.on_path[node.index()] {
            return Err(invalid(format!("node cycle: {what} is its own ancestor")));
        }
        if depth > MAX_NODE_DEPTH {
            return Err(invalid(format!("node tree deeper than {MAX_NODE_DEPTH} levels at {what}")));
        }
        self.instances += 1;
        if self.instances > MAX_NODE_INSTANCES {
            return Err(SceneError::TooLarge(format!("more than {MAX_NODE_INSTANCES} node instances")));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
        let world_f64 = parent * local;
        let world = world_f64.as_mat4();
        if !world.is_finite() {
            return Err(invalid(format!("{what}: non-finite transform")));
        }
        if self.camera.is_none() {
            if let Some(cam) = node.camera() {
                self.take_camera(&cam, world, &what)?;
            }
        }
        if let Some(light) = node.light() {
            self.take_light(&light, world, node.name().unwrap_or(""), &what)?;
        }
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                self.instance(&mesh, &prim, world, node.name().unwrap_or(""), &what)?;
            }
        }
        self.on_path[node.index()] = true;
        for child in node.children() {
            self.visit(&child, world_f64, depth + 1)?;
        }
        self.on_path[node.index()] = false;
        Ok(())
    }

    fn take_camera(&mut self, cam: &gltf::Camera, world: Mat4, node: &str) -> Result<(), SceneError> {
        let what = label("camera", cam.index(), cam.name());
        let gltf::camera::Projection::Perspective(p) = cam.projection() else {
            self.warnings.push(format!("{what} on {node} is orthographic: ignored"));
            return Ok(());
        };
        let yfov = p.yfov();
        if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
            return Err(invalid(format!("{what}: yfov {yfov} is not in (0, π)")));
        }
        let position = world.transform_point3(Vec3::ZERO);
        let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        let up = world.transform_vector3(Vec3::Y).normalize_or_zero();
        if forward == Vec3::ZERO || up == Vec3::ZERO || forward.cross(up).length() < 1e-6 {
            return Err(invalid(format!("{what} on {node}: degenerate camera transform")));
        }
        self.camera = Some(Camera::look_at(position, position + forward, up, yfov));
        Ok(())
    }

    /// A punctual light at its node, converted to radiometric units at 683 lm/W
    /// (`docs/CONTRACTS.md`, "Punctual lights").
    fn take_light(
        &mut self,
        light: &gltf::khr_lights_punctual::Light,
        world: Mat4,
        node_name: &str,
        node: &str,
    ) -> Result<(), SceneError> {
        use gltf::khr_lights_punctual::Kind;
        let what = label("light", light.index(), light.name());
        if self.lights.len() >= MAX_LIGHTS {
            return Err(SceneError::TooLarge(format!("more than {MAX_LIGHTS} punctual lights")));
        }
        let intensity = light.intensity();
        let colour = light.color();
        if !(intensity.is_finite() && intensity >= 0.0)
            || colour.iter().any(|c| !(c.is_finite() && *c >= 0.0))
        {
            return Err(invalid(format!("{what}: intensity and colour must be finite and non-negative")));
        }
        let range = match light.range() {
            None => f32::INFINITY,
            Some(r) if r.is_finite() && r > 0.0 => r,
            Some(r) => return Err(invalid(format!("{what}: range {r} is not positive"))),
        };
        let position = world.transform_point3(Vec3::ZERO);
        let direction = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        if !position.is_finite() {
            return Err(invalid(format!("{what} on {node}: non-finite position")));
        }
        let shape = match light.kind() {
            Kind::Point => LightShape::Point { position, range },
            Kind::Spot { inner_cone_angle, outer_cone_angle } => {
                let half_pi = std::f32::consts::FRAC_PI_2;
                let angles_ok = inner_cone_angle.is_finite()
                    && outer_cone_angle.is_finite()
                    && (0.0..outer_cone_angle).contains(&inner_cone_angle)
                    && outer_cone_angle <= half_pi + 1e-6;
                if !angles_ok {
                    return Err(invalid(format!(
                        "{what}: spot cone angles inner {inner_cone_angle}, outer {outer_cone_angle} \
                         need 0 <= inner < outer <= pi/2"
                    )));
                }
                if direction == Vec3::ZERO {
                    return Err(invalid(format!("{what} on {node}: degenerate light transform")));
                }
                LightShape::Spot {
                    position,
                    direction,
                    cos_inner: inner_cone_angle.cos(),
                    cos_outer: outer_cone_angle.min(half_pi).cos(),
                    range,
                }
            }
            Kind::Directional => {
                if direction == Vec3::ZERO {
                    return Err(invalid(format!("{what} on {node}: degenerate light transform")));
                }
                LightShape::Directional { direction }
            }
        };
        let scale = intensity / LUMENS_PER_WATT;
        self.lights.push(Light {
            name: light.name().unwrap_or("").to_string(),
            node_name: node_name.to_string(),
            shape,
            intensity: Rgb::new(colour[0] * scale, colour[1] * scale, colour[2] * scale),
        });
        Ok(())
    }

    fn material(&mut self, m: &gltf::Material) -> Result<&MaterialInfo, SceneError> {
        let index = m.index();
        if !self.material_ids.contains_key(&index) {
            let what = match index {
                Some(i) => label("material", i, m.name()),
                None => "the default material".to_string(),
            };
            let (material, emission) = convert_material(
                m,
                &what,
                (&self.buffers, self.origin, &mut self.textures),
                &mut self.warnings,
            )?;
            let id = MaterialId(self.materials.len() as u32);
            self.materials.push(material);
            self.material_labels.push(what);
            self.material_ids.insert(index, MaterialInfo { id, emission, double_sided: m.double_sided() });
        }
        self.material_ids.get(&index).ok_or_else(|| invalid("material table".into()))
    }

    /// Material `id` with its base texture (`base`) or emissive texture (`glow`) replaced by
    /// their means (which its factors already hold), made once per material.
    fn without_textures(&mut self, id: MaterialId, base: bool, glow: bool) -> MaterialId {
        let key = (id.0, base, glow);
        if let Some(&plain) = self.untextured.get(&key) {
            return plain;
        }
        let mut m = self.materials[id.0 as usize].clone();
        if base {
            m.base_texture = None;
        }
        if glow {
            m.emissive_texture = None;
        }
        let plain = MaterialId(self.materials.len() as u32);
        self.materials.push(m);
        self.material_labels.push(self.material_labels[id.0 as usize].clone());
        self.untextured.insert(key, plain);
        plain
    }

    fn instance(
        &mut self,
        mesh: &gltf::Mesh,
        prim: &gltf::Primitive,
        world: Mat4,
        node_name: &str,
        node: &str,
    ) -> Result<(), SceneError> {
        let key = (mesh.index(), prim.index());
        let what = format!("{}, primitive {}", label("mesh", mesh.index(), mesh.name()), prim.index());
        if !self.primitives.contains_key(&key) {
            let local =
                read_primitive(prim, &self.buffers, &what, &mut self.warnings, &mut self.element_budget)?;
            self.primitives.insert(key, local);
        }
        let Some(Some(local)) = self.primitives.get(&key) else {
            return Ok(());
        };
        let count = local.triangles.len();
        self.triangles += count;
        if self.triangles > MAX_TRIANGLES {
            return Err(SceneError::TooLarge(format!(
                "more than {MAX_TRIANGLES} triangles ({what} under {node} brings the total to {})",
                self.triangles
            )));
        }
        let info = self.material(&prim.material())?;
        let (id, emission, double_sided) = (info.id, info.emission, info.double_sided);
        // Only the corners of triangles are transformed: the work is bounded by MAX_TRIANGLES
        // whatever the vertex count.
        let mirrored = world.determinant() < 0.0;
        let texture = self.materials[id.0 as usize].base_texture.clone();
        let glow = self.materials[id.0 as usize].emissive_texture.clone();
        // The corners carry one set of coordinates: the base texture's, else the emissive one's.
        let set = texture.as_ref().or(glow.as_ref()).map(|t| t.tex_coord);
        let Some(Some(local)) = self.primitives.get(&key) else {
            return Ok(());
        };
        let has_uvs = local.texcoord_set(set).is_some();
        let glow = glow.filter(|g| Some(g.tex_coord) == set && has_uvs);
        let lost_glow = self.materials[id.0 as usize].emissive_texture.is_some() && glow.is_none();
        if lost_glow {
            self.warnings.push(format!(
                "{what}: its emissive texture has no coordinates of its own set: its mean used"
            ));
        }
        let lost_texture = texture.is_some() && !has_uvs;
        if lost_texture {
            self.warnings.push(format!(
                "{what}: its material's texture coordinates are missing: the texture's mean used"
            ));
        }
        // A texture the primitive cannot read is its mean, in the image as in transport.
        let id =
            if lost_texture || lost_glow { self.without_textures(id, lost_texture, lost_glow) } else { id };
        // Again: `without_textures` needed the importer mutably.
        let Some(Some(local)) = self.primitives.get(&key) else {
            return Ok(());
        };
        let uvs = local.texcoord_set(set);
        // Normals go through the inverse transpose; a singular transform keeps them flat.
        let normal_matrix = {
            let m = glam::Mat3::from_mat4(world);
            (m.determinant().abs() > f32::MIN_POSITIVE).then(|| m.inverse().transpose())
        };
        let shading = local.normals.as_ref().zip(normal_matrix);
        let mut corner_normals: Vec<[Vec3; 3]> = Vec::with_capacity(local.triangles.len());
        let mut corners = Vec::with_capacity(local.triangles.len());
        for t in &local.triangles {
            let [na, nb, nc] = match shading {
                Some((n, m)) => t.map(|i| (m * n[i as usize]).normalize_or_zero()),
                None => [Vec3::ZERO; 3],
            };
            corner_normals.push(if mirrored { [na, nc, nb] } else { [na, nb, nc] });
            let [a, b, c] = t.map(|i| world.transform_point3(local.positions[i as usize]));
            if !(a.is_finite() && b.is_finite() && c.is_finite()) {
                return Err(invalid(format!(
                    "{what} under {node}: a vertex position overflows under the node transform"
                )));
            }
            let [ta, tb, tc] = match uvs {
                Some(uv) => t.map(|i| uv[i as usize]),
                None => [Vec2::ZERO; 3],
            };
            corners.push(if mirrored { ([a, c, b], [ta, tc, tb]) } else { ([a, b, c], [ta, tb, tc]) });
        }
        let tri = |k: usize| {
            let (c, t) = &corners[k];
            Polygon::new(c, id, emission, node_name.to_string()).map(|mut p| {
                p.texcoords = [t[0], t[1], t[2], t[0]];
                let n = corner_normals[k];
                // A normal on the back of its face means the file's winding disagrees with it:
                // the geometric normal stands.
                if n.iter().all(|v| v.dot(p.normal) > 0.0) {
                    p.normals = [n[0], n[1], n[2], n[0]];
                }
                p
            })
        };
        let triangles = &corners;
        let mut out = Vec::new();
        let mut i = 0;
        while i < triangles.len() {
            let Some(a) = tri(i) else {
                self.degenerate_dropped += 1;
                i += 1;
                continue;
            };
            let quad = (i + 1 < triangles.len())
                .then(|| tri(i + 1))
                .flatten()
                .and_then(|b| merge_quad(&a, &b).map(|q| (q, b)))
                .and_then(|(q, b)| {
                    let uv = quad_texcoords(&a, &b, &q, uvs.is_some())?;
                    let mut p = Polygon::new(&q, id, emission, node_name.to_string())?;
                    p.texcoords = uv;
                    if a.normals[0] != Vec3::ZERO && b.normals[0] != Vec3::ZERO {
                        p.normals = quad_corner_values(&a, &b, &q, |t| t.normals)?;
                    }
                    Some(p)
                });
            match quad {
                Some(q) => {
                    out.push(q);
                    i += 2;
                }
                None => {
                    out.push(a);
                    i += 1;
                }
            }
        }
        if let (Some(t), Some(_)) = (&texture, uvs) {
            for p in &mut out {
                p.tint = footprint_tint(p, t);
            }
        }
        if let Some(g) = &glow {
            for p in &mut out {
                p.emissive_tint = footprint_tint(p, g);
                p.emission = p.emission * p.emissive_tint;
            }
        }
        if double_sided {
            let backs: Vec<Polygon> = out
                .iter()
                .filter_map(|p| {
                    let mut corners = p.corners().to_vec();
                    corners[1..].reverse();
                    let mut uv = p.texcoords;
                    uv[1..p.corner_count as usize].reverse();
                    let mut normals = p.normals.map(|n| -n);
                    normals[1..p.corner_count as usize].reverse();
                    Polygon::new(&corners, id, Rgb::BLACK, node_name.to_string()).map(|mut b| {
                        b.texcoords = uv;
                        b.normals = normals;
                        b.tint = p.tint;
                        b.twinned = true;
                        b
                    })
                })
                .collect();
            for p in &mut out {
                p.twinned = true;
            }
            out.extend(backs);
        }
        self.polygons.extend(out);
        Ok(())
    }
}
