//! The internal scene: input polygons, materials, emitters and a camera, as imported from glTF.
//!
//! Everything downstream (geometry, solver, render, reference) reads only these types; the glTF
//! specifics live in [`gltf_import`]. Conventions are those of `docs/CONTRACTS.md` ("Scene
//! conventions").

pub mod export;
pub mod gltf_import;
pub mod light;
pub mod samples;
pub mod texture;

use std::collections::BTreeMap;

use glam::{DVec3, Vec2, Vec3};
use serde::Serialize;

use crate::rgb::Rgb;

pub use gltf_import::{load_path, load_slice};
pub use light::{Light, LightShape, Sky};

/// Index of a material in [`Scene::materials`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct MaterialId(pub u32);

/// A planar convex input patch: a triangle or a quad (`vertices[3]` unused for triangles).
///
/// The front face is the side the normal points to (counter-clockwise winding, glTF's rule).
/// A double-sided glTF surface is imported as two polygons back to back, so every polygon here
/// is one-sided.
#[derive(Clone, Debug)]
pub struct Polygon {
    /// Corners in counter-clockwise order seen from the front; for a quad, `v0 v1 v2 v3`
    /// bilinearly parameterised as `(0,0) (1,0) (1,1) (0,1)`.
    pub vertices: [Vec3; 4],
    /// 3 or 4.
    pub corner_count: u8,
    /// Unit normal of the front face.
    pub normal: Vec3,
    /// Surface area.
    pub area: f32,
    /// The material of this polygon.
    pub material: MaterialId,
    /// Emitted radiance of the front face (uniform, diffuse).
    pub emission: Rgb,
    /// Name of the glTF node the polygon came from ("" when unnamed).
    pub node_name: String,
    /// Texture coordinates of the corners (of the material's base texture's set; zero when
    /// it has none).
    pub texcoords: [Vec2; 4],
    /// The polygon's mean of its material's base texture over its own part of it, over the
    /// whole texture's mean (1 without a texture): its diffuse reflectance is the material's
    /// times this.
    pub tint: Rgb,
    /// Shading normals of the corners (glTF's `NORMAL`, unit, on the front's side), or zero
    /// where the file has none: the image and the path tracer tilt the lobe and the cosine of
    /// punctual lights by them, so a tessellated curved surface shades smoothly.
    pub normals: [Vec3; 4],
    /// True when the polygon has a twin back to back (a `doubleSided` surface): rays meet
    /// only the face of the two that looks at them, never the coplanar back of the other.
    pub twinned: bool,
    /// The polygon's mean of its material's emissive texture over its own part of it, over the
    /// texture's mean (1 without one): its emission is the material's times this.
    pub emissive_tint: Rgb,
}

impl Polygon {
    /// A polygon from its corners (3 or 4), computing normal and area. `None` when degenerate.
    pub fn new(corners: &[Vec3], material: MaterialId, emission: Rgb, node_name: String) -> Option<Polygon> {
        if !(3..=4).contains(&corners.len()) || corners.iter().any(|c| !c.is_finite()) {
            return None;
        }
        let mut vertices = [corners[0]; 4];
        vertices[..corners.len()].copy_from_slice(corners);
        let mut cross = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        if corners.len() == 4 {
            cross += (corners[2] - corners[0]).cross(corners[3] - corners[0]);
        }
        let area = 0.5 * cross.length();
        if !(area.is_finite() && area > 0.0) {
            return None;
        }
        let scale = corners.iter().map(|c| (*c - corners[0]).length()).fold(0.0, f32::max);
        // A sliver whose area is negligible against its extent is as good as degenerate.
        if area <= 1e-12 * scale * scale {
            return None;
        }
        Some(Polygon {
            vertices,
            corner_count: corners.len() as u8,
            normal: cross / (2.0 * area),
            area,
            material,
            emission,
            node_name,
            texcoords: [Vec2::ZERO; 4],
            tint: Rgb::splat(1.0),
            normals: [Vec3::ZERO; 4],
            twinned: false,
            emissive_tint: Rgb::splat(1.0),
        })
    }

    /// The shading normal at the polygon's parameter `uv`: the corners' normals interpolated as
    /// [`Polygon::texcoord`] interpolates coordinates; the geometric normal without them, or
    /// where the interpolation would turn to the back.
    pub fn shading_normal(&self, uv: Vec2) -> Vec3 {
        if self.normals[0] == Vec3::ZERO {
            return self.normal;
        }
        let n = self.interpolate(self.normals, uv).normalize_or_zero();
        if n.dot(self.normal) > 1e-3 {
            n
        } else {
            self.normal
        }
    }

    /// Texture coordinates at the polygon's parameter `uv` (see `geometry::patch::polygon_uv`):
    /// barycentric on a triangle, bilinear on a quad.
    pub fn texcoord(&self, uv: Vec2) -> Vec2 {
        self.interpolate(self.texcoords, uv)
    }

    /// Per-corner values at parameter `uv`: barycentric on a triangle, bilinear on a quad.
    fn interpolate<T>(&self, [a, b, c, d]: [T; 4], uv: Vec2) -> T
    where
        T: Copy + std::ops::Add<Output = T> + std::ops::Sub<Output = T> + std::ops::Mul<f32, Output = T>,
    {
        let lerp = |p: T, q: T, t: f32| p + (q - p) * t;
        if self.is_triangle() {
            a + (b - a) * uv.x + (c - a) * uv.y
        } else {
            lerp(lerp(a, b, uv.x), lerp(d, c, uv.x), uv.y)
        }
    }

    /// The corners actually used (3 or 4).
    pub fn corners(&self) -> &[Vec3] {
        &self.vertices[..self.corner_count as usize]
    }

    /// True for a triangle, false for a quad.
    pub fn is_triangle(&self) -> bool {
        self.corner_count == 3
    }

    /// Centroid of the corners.
    pub fn centroid(&self) -> Vec3 {
        self.corners().iter().copied().sum::<Vec3>() / self.corner_count as f32
    }
}

/// A surface material: the paper's BRDF `fr = ρd/π + ρs fg(α)` (section 4.1).
#[derive(Clone, Debug, Serialize)]
pub struct Material {
    /// glTF material name ("" when unnamed).
    pub name: String,
    /// Lambertian reflectance ρd per channel, in [0, 1].
    pub diffuse: Rgb,
    /// Glossy reflectance ρs per channel (after the energy scaling of `docs/CONTRACTS.md`, "Energy of
    /// the glossy lobe").
    pub specular: Rgb,
    /// Blinn facet-distribution exponent α of the glossy lobe.
    pub exponent: f32,
    /// Horizon bound of the self-shadowing term, in radians (default 85°).
    pub theta_bound: f32,
    /// The base colour texture, whose mean is already in `diffuse`.
    #[serde(skip)]
    pub base_texture: Option<texture::BaseTexture>,
    /// The emissive texture, whose mean is already in the emission of the material's polygons.
    #[serde(skip)]
    pub emissive_texture: Option<texture::BaseTexture>,
}

impl Material {
    /// A Lambertian material of reflectance `diffuse`.
    pub fn lambertian(name: &str, diffuse: Rgb) -> Material {
        Material {
            name: name.to_string(),
            diffuse,
            specular: Rgb::BLACK,
            exponent: 0.0,
            theta_bound: 85f32.to_radians(),
            base_texture: None,
            emissive_texture: None,
        }
    }

    /// True when the glossy lobe carries any light: the reflector then needs three-point triples.
    pub fn is_glossy(&self) -> bool {
        self.specular.max_channel() > 0.0
    }

    /// True when the material reflects any light at all.
    pub fn reflects(&self) -> bool {
        self.diffuse.max_channel() > 0.0 || self.is_glossy()
    }
}

/// A perspective pinhole camera looking down its local -Z with Y up.
#[derive(Clone, Debug, Serialize)]
pub struct Camera {
    /// Eye position.
    pub position: Vec3,
    /// Unit viewing direction.
    pub forward: Vec3,
    /// Unit up vector, orthogonal to `forward`.
    pub up: Vec3,
    /// Vertical field of view in radians.
    pub yfov: f32,
}

/// Largest magnitude of a camera coordinate a request or `--camera` may give.
pub const MAX_CAMERA_COORDINATE: f64 = 1e12;

/// Why a look-at names no camera.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CameraError {
    #[error("camera: target must differ from position")]
    TargetIsPosition,
    #[error("camera: up must be non-zero and not parallel to the view direction")]
    BadUp,
}

impl Camera {
    /// A camera at `position` looking at `target`, with `up` as a hint.
    pub fn look_at(position: Vec3, target: Vec3, up: Vec3, yfov: f32) -> Camera {
        let forward = (target - position).normalize_or(Vec3::NEG_Z);
        let right = forward.cross(up).normalize_or(Vec3::X);
        Camera { position, forward, up: right.cross(forward), yfov }
    }

    /// A look-at given in the file's coordinates (f64), for a scene whose coordinates are the
    /// file's less `origin` (see `Scene::origin`): the camera in the scene's own. Refused when
    /// the target is the position (in f32 too) or `up` is zero or along the view.
    pub fn look_at_in_file(
        (position, target, up): (DVec3, DVec3, DVec3),
        yfov: f32,
        origin: DVec3,
    ) -> Result<Camera, CameraError> {
        let (position, target) = (position - origin, target - origin);
        let forward = target - position;
        if forward.length() <= 1e-6 * position.length().max(1.0)
            || (target.as_vec3() - position.as_vec3()).length() == 0.0
        {
            return Err(CameraError::TargetIsPosition);
        }
        if up.length() == 0.0 || forward.cross(up).length() <= 1e-6 * forward.length() * up.length() {
            return Err(CameraError::BadUp);
        }
        Ok(Camera::look_at(position.as_vec3(), target.as_vec3(), up.normalize().as_vec3(), yfov))
    }

    /// Unit right vector.
    pub fn right(&self) -> Vec3 {
        self.forward.cross(self.up).normalize_or(Vec3::X)
    }

    /// The unit direction of the ray through image-plane point `(sx, sy)` in [0, 1]^2
    /// (x to the right, y downwards) for an image of aspect `width / height`.
    pub fn ray_direction(&self, sx: f32, sy: f32, aspect: f32) -> Vec3 {
        let h = (0.5 * self.yfov).tan();
        let w = h * aspect;
        let x = (2.0 * sx - 1.0) * w;
        let y = (1.0 - 2.0 * sy) * h;
        (self.forward + self.right() * x + self.up * y).normalize()
    }
}

/// An imported scene, ready for the solver.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The input patches (k of them).
    pub polygons: Vec<Polygon>,
    /// Materials, indexed by [`MaterialId`].
    pub materials: Vec<Material>,
    /// The camera (from the file, or a default view of the bounding box).
    pub camera: Camera,
    /// Triangles dropped as degenerate at import.
    pub degenerate_dropped: usize,
    /// Sentences for the user: default camera used, ρs scaled for energy, ...
    pub warnings: Vec<String>,
    /// Lights that are not surfaces: punctual lights and the sky's parts.
    pub lights: Vec<Light>,
    /// Where this scene's origin lies in the file's coordinates: zero, unless the importer moved
    /// a scene far from the origin to it (coordinates a user gives or reads, such as a
    /// request's camera, are the file's).
    pub origin: glam::DVec3,
}

impl Scene {
    /// A scene of these polygons, materials and camera alone: no other lights, at the file's
    /// origin, nothing dropped and nothing to warn of.
    pub fn new(polygons: Vec<Polygon>, materials: Vec<Material>, camera: Camera) -> Scene {
        Scene {
            polygons,
            materials,
            camera,
            degenerate_dropped: 0,
            warnings: Vec::new(),
            lights: Vec::new(),
            origin: glam::DVec3::ZERO,
        }
    }

    /// The material of polygon `p`.
    pub fn material_of(&self, p: &Polygon) -> &Material {
        &self.materials[p.material.0 as usize]
    }

    /// The diffuse reflectance polygon `p` has in transport: its material's, times its share of
    /// the base texture.
    pub fn diffuse_of(&self, p: &Polygon) -> Rgb {
        self.material_of(p).diffuse * p.tint
    }

    /// What the emissive texel at parameter `uv` of polygon `p` is over the polygon's uniform
    /// emission, per channel (1 without an emissive texture).
    pub fn emission_ratio(&self, p: &Polygon, uv: Vec2) -> Rgb {
        match &self.material_of(p).emissive_texture {
            Some(t) if !p.emission.is_black() => t.at(p.texcoord(uv)).ratio(t.texture.mean * p.emissive_tint),
            _ => Rgb::splat(1.0),
        }
    }

    /// The texture transport reads on polygon `p`, if any: the emissive texture of an emitter
    /// (`true`), the base colour texture of a reflector (`false`); with the polygon's tint of it.
    pub fn transport_texture(&self, p: &Polygon) -> Option<(&texture::BaseTexture, Rgb, bool)> {
        let m = self.material_of(p);
        if p.emission.is_black() {
            m.base_texture.as_ref().map(|t| (t, p.tint, false))
        } else {
            m.emissive_texture.as_ref().map(|t| (t, p.emissive_tint, true))
        }
    }

    /// What the [transport texture](Scene::transport_texture) of polygon `p` averages over a
    /// part of it, over its mean over the whole polygon: `params` are the part's points as
    /// polygon parameters (not read when `p` has none). `(reflectance, emission)` ratios.
    pub fn part_tint(&self, p: &Polygon, params: impl Iterator<Item = Vec2>) -> Option<(Rgb, Rgb)> {
        let (t, tint, emits) = self.transport_texture(p)?;
        let r = t.mean_over(p, params).ratio(t.texture.mean * tint);
        Some(if emits { (Rgb::splat(1.0), r) } else { (r, Rgb::splat(1.0)) })
    }

    /// The diffuse reflectance at parameter `uv` of polygon `p` (the texel there, for a
    /// textured material), and what it is over the polygon's transport reflectance
    /// ([`Scene::diffuse_of`]), per channel: 1 without a texture.
    pub fn diffuse_at(&self, p: &Polygon, uv: Vec2) -> (Rgb, Rgb) {
        let m = self.material_of(p);
        match &m.base_texture {
            Some(t) if p.emission.is_black() => {
                let r = t.at(p.texcoord(uv)).ratio(t.texture.mean * p.tint);
                (self.diffuse_of(p) * r, r)
            }
            _ => (self.diffuse_of(p), Rgb::splat(1.0)),
        }
    }

    /// Axis-aligned bounds of all polygons, `(min, max)`.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for c in self.polygons.iter().flat_map(|p| p.corners().iter()) {
            lo = lo.min(*c);
            hi = hi.max(*c);
        }
        if self.polygons.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            (lo, hi)
        }
    }

    /// Length of the bounding-box diagonal: the scene's length scale.
    pub fn scale(&self) -> f32 {
        let (lo, hi) = self.bounds();
        (hi - lo).length().max(f32::MIN_POSITIVE)
    }

    /// Total surface area of the input polygons: the area scale Aeps is measured against
    /// (unlike the bounding box, it does not change when the scene is rotated).
    pub fn total_area(&self) -> f32 {
        self.polygons.iter().map(|p| p.area as f64).sum::<f64>() as f32
    }

    /// True when some polygon or light emits light.
    pub fn has_emitter(&self) -> bool {
        self.polygons.iter().any(|p| !p.emission.is_black())
            || self.lights.iter().any(|l| !l.intensity.is_black())
    }

    /// Replace the sky (none when `sky` is `None`): its parts go after the other lights.
    pub fn set_sky(&mut self, sky: Option<[Light; 2]>) {
        self.lights.retain(|l| !l.shape.is_sky());
        self.lights.extend(sky.into_iter().flatten());
    }

    /// Replace emitted radiance by name: each key is a material name or a node name; every
    /// polygon of that material or node that emits in the imported scene gets the new radiance.
    /// A key may also name a light or its node (its new intensity, in the units of
    /// [`Light::intensity`]), `sky` sets both parts of the sky, `sky_zenith` and `sky_horizon`
    /// one. Apply overrides to a freshly imported scene (an emitter set to black no longer
    /// matches). Returns the keys that matched nothing.
    pub fn override_lights(&mut self, lights: &BTreeMap<String, Rgb>) -> Vec<String> {
        let mut unmatched = Vec::new();
        for (name, radiance) in lights {
            let mut matched = false;
            for l in &mut self.lights {
                let sky = name == "sky" && l.shape.is_sky();
                if sky || &l.name == name || (!l.node_name.is_empty() && &l.node_name == name) {
                    l.intensity = *radiance;
                    matched = true;
                }
            }
            for p in &mut self.polygons {
                let mat = &self.materials[p.material.0 as usize];
                if (&mat.name == name || &p.node_name == name) && !p.emission.is_black() {
                    p.emission = *radiance * p.emissive_tint;
                    matched = true;
                }
            }
            if !matched {
                unmatched.push(name.clone());
            }
        }
        unmatched
    }
}

/// Why a scene could not be imported. Every message names the offending item.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read {path}: {reason}")]
    Io {
        /// The path as given.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// The bytes are not glTF 2.0 (JSON or GLB) or fail glTF validation.
    #[error("not a valid glTF file: {0}")]
    Format(String),
    /// A buffer, accessor, index, number or reference is unusable.
    #[error("{0}")]
    Invalid(String),
    /// The scene is larger than the configured limits.
    #[error("scene too large: {0}")]
    TooLarge(String),
    /// Nothing to render.
    #[error("the scene has no surface geometry (no triangle primitives in the default scene)")]
    Empty,
}

/// The six inward-facing quads of the box `lo..hi` (floor, ceiling, back, front, left, right),
/// for the library's own tests.
#[cfg(test)]
pub(crate) fn box_corners(lo: Vec3, hi: Vec3) -> [[Vec3; 4]; 6] {
    let v = |x: bool, y: bool, z: bool| {
        Vec3::new(if x { hi.x } else { lo.x }, if y { hi.y } else { lo.y }, if z { hi.z } else { lo.z })
    };
    let (f, t) = (false, true);
    [
        [v(f, f, f), v(f, f, t), v(t, f, t), v(t, f, f)],
        [v(f, t, f), v(t, t, f), v(t, t, t), v(f, t, t)],
        [v(f, f, f), v(t, f, f), v(t, t, f), v(f, t, f)],
        [v(f, f, t), v(f, t, t), v(t, t, t), v(t, f, t)],
        [v(f, f, f), v(f, t, f), v(f, t, t), v(f, f, t)],
        [v(t, f, f), v(t, f, t), v(t, t, t), v(t, t, f)],
    ]
}
