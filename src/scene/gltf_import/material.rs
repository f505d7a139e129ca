//! glTF materials to the paper's BRDF: `extras.glossy`, the metallic-roughness mapping, the
//! base colour texture's mean, and the energy check of `docs/CONTRACTS.md` ("Energy of the glossy
//! lobe", under "Scene conventions").

use std::collections::HashMap;
use std::sync::Arc;

use super::validate::{invalid, shorten};
use super::{decode_texture, Origin, LAMBERTIAN_EXPONENT, MAX_DERIVED_EXPONENT, MAX_EXPONENT};
use crate::rgb::Rgb;
use crate::scene::texture::{BaseTexture, Texture, Wrap};
use crate::scene::{Material, MaterialId, SceneError};

/// `material.extras.glossy`.
struct GlossyExtras {
    exponent: f64,
    specular: [f64; 3],
    diffuse: Option<[f64; 3]>,
    theta_bound_deg: Option<f64>,
}

impl GlossyExtras {
    /// Reads the object, naming the field that is missing or of the wrong type.
    fn parse(g: &serde_json::Value, what: &str) -> Result<GlossyExtras, SceneError> {
        let bad = |field: &str, expected: &str| {
            invalid(format!("{what}: extras.glossy.{field} must be {expected}"))
        };
        let number = |field: &str| -> Result<Option<f64>, SceneError> {
            match g.get(field) {
                None => Ok(None),
                Some(v) => v.as_f64().map(Some).ok_or_else(|| bad(field, "a number")),
            }
        };
        let triple = |field: &str| -> Result<Option<[f64; 3]>, SceneError> {
            let Some(v) = g.get(field) else {
                return Ok(None);
            };
            match v.as_array().map(|a| a.iter().map(|c| c.as_f64()).collect::<Option<Vec<f64>>>()) {
                Some(Some(c)) if c.len() == 3 => Ok(Some([c[0], c[1], c[2]])),
                _ => Err(bad(field, "an array of three numbers [r, g, b]")),
            }
        };
        if !g.is_object() {
            return Err(invalid(format!("{what}: extras.glossy must be an object")));
        }
        Ok(GlossyExtras {
            exponent: number("exponent")?.ok_or_else(|| bad("exponent", "given"))?,
            specular: triple("specular")?.ok_or_else(|| bad("specular", "given"))?,
            diffuse: triple("diffuse")?,
            theta_bound_deg: number("theta_bound_deg")?,
        })
    }
}

/// An imported material with what the polygons need besides the BRDF.
pub(super) struct MaterialInfo {
    pub(super) id: MaterialId,
    pub(super) emission: Rgb,
    pub(super) double_sided: bool,
}

fn reflectance(v: [f64; 3], what: &str, field: &str) -> Result<Rgb, SceneError> {
    if v.iter().any(|c| !c.is_finite() || *c < 0.0 || *c > 1.0) {
        return Err(invalid(format!("{what}: {field} {v:?} is not a reflectance in [0, 1]")));
    }
    Ok(Rgb::new(v[0] as f32, v[1] as f32, v[2] as f32))
}

fn widen(v: [f32; 3]) -> [f64; 3] {
    v.map(f64::from)
}

/// Base colour textures, each image decoded at most once.
pub(super) struct Textures {
    pub(super) decoded: HashMap<usize, Result<Arc<Texture>, String>>,
    pub(super) pixel_budget: u64,
}

impl Textures {
    fn get(
        &mut self,
        image: &gltf::Image,
        buffers: &[Vec<u8>],
        origin: Origin,
    ) -> Result<Arc<Texture>, String> {
        if let Some(t) = self.decoded.get(&image.index()) {
            return t.clone();
        }
        let t = decode_texture(image, buffers, origin, &mut self.pixel_budget).map(Arc::new);
        self.decoded.insert(image.index(), t.clone());
        t
    }
}

fn wrap(mode: gltf::texture::WrappingMode) -> Wrap {
    match mode {
        gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
    }
}

/// The material's base colour texture as it binds it: texture set, transform, wrap modes.
fn base_texture(
    m: &gltf::Material,
    info: &gltf::texture::Info,
    texture: Arc<Texture>,
    what: &str,
    warnings: &mut Vec<String>,
) -> Result<BaseTexture, SceneError> {
    let sampler = info.texture().sampler();
    let (mut tex_coord, mut transform) = (info.tex_coord(), glam::Mat3::IDENTITY);
    if let Some(t) = info.texture_transform() {
        let (offset, rotation, scale) = (t.offset(), t.rotation(), t.scale());
        if !(offset.iter().chain(&scale).all(|v| v.is_finite()) && rotation.is_finite()) {
            return Err(invalid(format!("{what}: KHR_texture_transform has a non-finite number")));
        }
        transform = BaseTexture::transform_from(offset, rotation, scale);
        tex_coord = t.tex_coord().unwrap_or(tex_coord);
    }
    let cutoff = match m.alpha_mode() {
        gltf::material::AlphaMode::Opaque => None,
        gltf::material::AlphaMode::Mask => Some(m.alpha_cutoff().unwrap_or(0.5)),
        gltf::material::AlphaMode::Blend => {
            warnings.push(format!("{what}: alphaMode BLEND is modelled as MASK with cutoff 0.5"));
            Some(0.5)
        }
    };
    if let Some(c) = cutoff {
        if !c.is_finite() || c < 0.0 {
            return Err(invalid(format!("{what}: alphaCutoff {c} is not a non-negative number")));
        }
    }
    let factor_alpha = m.pbr_metallic_roughness().base_color_factor()[3];
    Ok(BaseTexture {
        texture,
        tex_coord,
        transform,
        wrap: (wrap(sampler.wrap_s()), wrap(sampler.wrap_t())),
        cutoff,
        factor_alpha: if factor_alpha.is_finite() { factor_alpha.clamp(0.0, 1.0) } else { 1.0 },
    })
}

/// The BRDF of a glTF material (see [`load_slice`] for the mapping) and its emission.
pub(super) fn convert_material(
    m: &gltf::Material,
    what: &str,
    (buffers, origin, textures): (&[Vec<u8>], Origin, &mut Textures),
    warnings: &mut Vec<String>,
) -> Result<(Material, Rgb), SceneError> {
    let pbr = m.pbr_metallic_roughness();
    let f = pbr.base_color_factor();
    let mut base = reflectance(widen([f[0], f[1], f[2]]), what, "baseColorFactor")?;
    let mut texture = None;
    if let Some(info) = pbr.base_color_texture() {
        match textures.get(&info.texture().source(), buffers, origin) {
            Ok(t) => {
                base = base * t.mean;
                texture = Some(base_texture(m, &info, t, what, warnings)?);
            }
            Err(why) => warnings.push(format!("{what}: base colour texture ignored ({why})")),
        }
    }
    let (metallic, roughness) = (pbr.metallic_factor(), pbr.roughness_factor());
    for (name, v) in [("metallicFactor", metallic), ("roughnessFactor", roughness)] {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(invalid(format!("{what}: {name} {v} is not in [0, 1]")));
        }
    }
    let name = m.name().unwrap_or("");
    let explicit = match m.extras().as_ref() {
        Some(raw) => {
            let extras: serde_json::Value = serde_json::from_str(raw.get())
                .map_err(|e| invalid(format!("{what}: extras: {}", shorten(&e.to_string(), 200))))?;
            match extras.get("glossy") {
                Some(g) => Some(GlossyExtras::parse(g, what)?),
                None => None,
            }
        }
        None => None,
    };
    let mut material = if let Some(g) = explicit {
        if !(g.exponent.is_finite() && (0.0..=MAX_EXPONENT as f64).contains(&g.exponent)) {
            return Err(invalid(format!("{what}: extras.glossy.exponent {} is not in [0, 1e6]", g.exponent)));
        }
        let bound = g.theta_bound_deg.unwrap_or(85.0);
        if !(bound.is_finite() && bound > 0.0 && bound <= 90.0) {
            return Err(invalid(format!("{what}: extras.glossy.theta_bound_deg {bound} is not in (0, 90]")));
        }
        let diffuse = match g.diffuse {
            Some(d) => reflectance(d, what, "extras.glossy.diffuse")?,
            None => base * (1.0 - metallic),
        };
        Material {
            name: name.to_string(),
            diffuse,
            specular: reflectance(g.specular, what, "extras.glossy.specular")?,
            exponent: g.exponent as f32,
            theta_bound: (bound as f32).to_radians(),
            base_texture: None,
            emissive_texture: None,
        }
    } else if metallic == 0.0 && roughness == 1.0 {
        Material::lambertian(name, base)
    } else {
        let a = roughness * roughness;
        let exponent = (2.0 / (a * a) - 2.0).clamp(0.0, MAX_DERIVED_EXPONENT);
        let specular = Rgb::splat(0.04 * (1.0 - metallic)) + base * metallic;
        let diffuse = base * (1.0 - metallic);
        if pbr.metallic_roughness_texture().is_some() {
            warnings.push(format!("{what}: metallic-roughness texture ignored (factors used)"));
        }
        if exponent < LAMBERTIAN_EXPONENT {
            let d = (diffuse + specular).min_scalar(1.0);
            warnings.push(format!(
                "{what}: metallic-roughness lobe (roughness {roughness}, metallic {metallic}, α = {exponent:.2}) is as broad as a Lambertian one: modelled as Lambertian with ρd = {:.3}, {:.3}, {:.3}",
                d.r, d.g, d.b
            ));
            Material::lambertian(name, d)
        } else {
            Material {
                name: name.to_string(),
                diffuse,
                specular,
                exponent,
                theta_bound: 85f32.to_radians(),
                base_texture: None,
                emissive_texture: None,
            }
        }
    };
    let e = m.emissive_factor();
    let strength = m.emissive_strength().unwrap_or(1.0);
    let mut emission = Rgb::from_array(e) * strength;
    if e.iter().any(|c| !c.is_finite() || *c < 0.0)
        || !(strength.is_finite() && strength >= 0.0)
        || !emission.is_finite()
    {
        return Err(invalid(format!(
            "{what}: emission {e:?} x strength {strength} is not a finite non-negative radiance"
        )));
    }
    if let Some(info) = m.emissive_texture().filter(|_| !emission.is_black()) {
        match textures.get(&info.texture().source(), buffers, origin) {
            Ok(t) => {
                emission = emission * t.mean;
                let mut e = base_texture(m, &info, t, what, warnings)?;
                e.cutoff = None;
                material.emissive_texture = Some(e);
            }
            Err(why) => warnings.push(format!("{what}: emissive texture ignored ({why})")),
        }
    }
    // A texture modulates the diffuse part only, and only where there is one; a cut-out
    // cuts whatever the material reflects.
    if material.diffuse.max_channel() > 0.0 || texture.as_ref().is_some_and(|t| t.cutoff.is_some()) {
        material.base_texture = texture;
    }
    Ok((material, emission))
}

/// Scale ρs so that `max over θi of (ρd + ρs albedo(θi))` is at most 1 in every channel.
pub(super) fn conserve_energy(m: &mut Material, what: &str, albedo: f32, warnings: &mut Vec<String>) {
    let (d, s) = (m.diffuse.to_array(), m.specular.to_array());
    let peak = (0..3).map(|c| d[c] + s[c] * albedo).fold(0.0, f32::max);
    if peak <= 1.0 {
        return;
    }
    let factor =
        (0..3).filter(|&c| s[c] > 0.0).map(|c| (1.0 - d[c]) / (s[c] * albedo)).fold(1.0, f32::min).max(0.0);
    m.specular *= factor;
    warnings.push(format!(
        "{what}: glossy reflectance ρs scaled by {factor:.4} to conserve energy (α = {}, peak directional albedo {peak:.3} > 1)",
        m.exponent
    ));
}
