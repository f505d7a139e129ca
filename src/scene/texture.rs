//! Base colour textures: decoded once to linear RGB, sampled bilinearly with glTF's wrap modes
//! through the material's texture transform (`KHR_texture_transform`).
//!
//! Transport takes each element's mean of the texture over its own part of it (the polygon's
//! `tint` against the whole texture's mean, and each element's against its polygon's: see
//! `Scene::part_tint`); the image and the path tracer read the texel at each hit point.

use std::sync::Arc;

use glam::{Mat3, Vec2};

use super::Polygon;
use crate::rgb::Rgb;

/// How texture coordinates outside [0, 1] map back into the texture (glTF's sampler modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    /// `REPEAT` (10497), glTF's default.
    Repeat,
    /// `CLAMP_TO_EDGE` (33071).
    Clamp,
    /// `MIRRORED_REPEAT` (33648).
    Mirror,
}

impl Wrap {
    fn index(self, i: i64, n: u32) -> usize {
        let n = i64::from(n.max(1));
        let j = match self {
            Wrap::Repeat => i.rem_euclid(n),
            Wrap::Clamp => i.clamp(0, n - 1),
            Wrap::Mirror => {
                let period = i.rem_euclid(2 * n);
                if period < n {
                    period
                } else {
                    2 * n - 1 - period
                }
            }
        };
        j as usize
    }
}

/// A decoded texture in linear RGB.
pub struct Texture {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Row-major texels, the first row at the top (glTF's texture coordinate v = 0).
    pub texels: Vec<Rgb>,
    /// The mean over every texel.
    pub mean: Rgb,
    /// Per texel coverage in [0, 1] (the image's alpha), empty for an opaque image.
    pub alpha: Vec<f32>,
}

impl std::fmt::Debug for Texture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Texture({}x{}, mean {:?})", self.width, self.height, self.mean)
    }
}

impl Texture {
    /// A texture from its texels (row-major, top row first).
    pub fn new(width: u32, height: u32, texels: Vec<Rgb>) -> Texture {
        let n = texels.len().max(1) as f64;
        let mut sum = [0f64; 3];
        for t in &texels {
            sum[0] += f64::from(t.r);
            sum[1] += f64::from(t.g);
            sum[2] += f64::from(t.b);
        }
        let mean = Rgb::new((sum[0] / n) as f32, (sum[1] / n) as f32, (sum[2] / n) as f32);
        Texture { width, height, texels, mean, alpha: Vec::new() }
    }

    /// Bilinear sample at texture coordinates `uv` (texel centres at half-integers).
    pub fn sample(&self, uv: Vec2, wrap: (Wrap, Wrap)) -> Rgb {
        if self.texels.is_empty() || !uv.is_finite() {
            return self.mean;
        }
        let (c, w) = self.footprint(uv, wrap);
        c.iter().zip(w).map(|(&i, w)| self.texels[i] * w).sum()
    }

    /// Bilinear coverage at `uv` (1 for an opaque image).
    pub fn coverage(&self, uv: Vec2, wrap: (Wrap, Wrap)) -> f32 {
        if self.alpha.is_empty() || !uv.is_finite() {
            return 1.0;
        }
        let (c, w) = self.footprint(uv, wrap);
        c.iter().zip(w).map(|(&i, w)| self.alpha[i] * w).sum()
    }

    /// The four texels around `uv` and their bilinear weights.
    fn footprint(&self, uv: Vec2, (wrap_s, wrap_t): (Wrap, Wrap)) -> ([usize; 4], [f32; 4]) {
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let at =
            |i: i64, j: i64| wrap_t.index(j, self.height) * self.width as usize + wrap_s.index(i, self.width);
        (
            [at(x0, y0), at(x0 + 1, y0), at(x0, y0 + 1), at(x0 + 1, y0 + 1)],
            [(1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy],
        )
    }
}

/// A material's base colour texture as glTF binds it.
#[derive(Clone, Debug)]
pub struct BaseTexture {
    /// The texels.
    pub texture: Arc<Texture>,
    /// Which `TEXCOORD_n` set it reads.
    pub tex_coord: u32,
    /// `KHR_texture_transform` as a matrix on `(u, v, 1)` (identity without it).
    pub transform: Mat3,
    /// The sampler's wrap modes along u and v.
    pub wrap: (Wrap, Wrap),
    /// `alphaMode: MASK`: texels whose coverage (times the factor's alpha) is under this are
    /// holes: rays pass through them and they reflect nothing.
    pub cutoff: Option<f32>,
    /// `baseColorFactor`'s alpha.
    pub factor_alpha: f32,
}

impl BaseTexture {
    /// The linear colour at texture coordinates `uv` (before the transform).
    pub fn at(&self, uv: Vec2) -> Rgb {
        self.texture.sample(self.transform.transform_point2(uv), self.wrap)
    }

    /// The mean colour over the points of polygon `p` at parameters `params` (holes count
    /// black: they reflect nothing).
    pub fn mean_over(&self, p: &Polygon, params: impl Iterator<Item = Vec2>) -> Rgb {
        let (mut sum, mut n) = (Rgb::BLACK, 0u32);
        for uv in params {
            let st = p.texcoord(uv);
            if !self.masked(st) {
                sum += self.at(st);
            }
            n += 1;
        }
        sum / n.max(1) as f32
    }

    /// True where the texture cuts a hole at texture coordinates `uv`.
    pub fn masked(&self, uv: Vec2) -> bool {
        match self.cutoff {
            Some(c) => {
                self.factor_alpha * self.texture.coverage(self.transform.transform_point2(uv), self.wrap) < c
            }
            None => false,
        }
    }

    /// `KHR_texture_transform`'s matrix: translation, then rotation, then scale, as the
    /// extension defines it (`T * R * S`).
    pub fn transform_from(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> Mat3 {
        let t = Mat3::from_translation(Vec2::from(offset));
        let (s, c) = rotation.sin_cos();
        // Columns (cos, -sin), (sin, cos): the sense Khronos' TextureTransformTest model checks
        // (its arrows point at the green markers only so).
        let r = Mat3::from_cols_array(&[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]);
        let sc = Mat3::from_scale(Vec2::from(scale));
        t * r * sc
    }
}

/// The centres of a `side` x `side` grid over the unit square as polygon parameters; on a
/// triangle folded onto it (`u + v <= 1`), so they stay uniform over its area.
pub fn stratified(side: u32, triangle: bool) -> impl Iterator<Item = Vec2> {
    (0..side * side).map(move |k| {
        let (u, v) = (((k % side) as f32 + 0.5) / side as f32, ((k / side) as f32 + 0.5) / side as f32);
        if triangle && u + v > 1.0 {
            Vec2::new(1.0 - u, 1.0 - v)
        } else {
            Vec2::new(u, v)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Texture {
        // 2x2: white, black / black, white.
        let (w, b) = (Rgb::splat(1.0), Rgb::BLACK);
        Texture::new(2, 2, vec![w, b, b, w])
    }

    #[test]
    fn texels_are_sampled_at_their_centres_with_the_wrap_modes() {
        let t = checker();
        let wrap = (Wrap::Repeat, Wrap::Repeat);
        assert_eq!(t.sample(Vec2::new(0.25, 0.25), wrap), Rgb::splat(1.0));
        assert_eq!(t.sample(Vec2::new(0.75, 0.25), wrap), Rgb::BLACK);
        assert_eq!(t.sample(Vec2::new(1.25, 0.25), wrap), Rgb::splat(1.0), "repeat");
        assert_eq!(t.sample(Vec2::new(1.25, 0.25), (Wrap::Clamp, Wrap::Clamp)), Rgb::BLACK, "clamp");
        assert_eq!(t.sample(Vec2::new(1.25, 0.25), (Wrap::Mirror, Wrap::Mirror)), Rgb::BLACK, "mirror");
        assert_eq!(t.mean, Rgb::splat(0.5));
    }

    #[test]
    fn the_texture_transform_scales_and_offsets_coordinates() {
        let m = BaseTexture::transform_from([0.5, 0.0], 0.0, [0.5, 1.0]);
        let p = m.transform_point2(Vec2::new(1.0, 1.0));
        assert!((p - Vec2::new(1.0, 1.0)).length() < 1e-6, "{p}");
        let quarter = BaseTexture::transform_from([0.0, 0.0], std::f32::consts::FRAC_PI_2, [1.0, 1.0]);
        let q = quarter.transform_point2(Vec2::new(1.0, 0.0));
        assert!((q - Vec2::new(0.0, -1.0)).length() < 1e-6, "{q}");
    }
}
