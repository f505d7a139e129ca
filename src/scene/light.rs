//! Lights that are not surfaces: glTF's punctual lights (`KHR_lights_punctual`) and an optional
//! sky. Both are radiometric here (`docs/CONTRACTS.md`, "Punctual lights"): a point or spot
//! light carries its radiant intensity in W/sr, a directional light the irradiance it gives a
//! surface facing it in W/m², the sky its radiance.
//!
//! Every light is linear in one colour (`intensity`): the solver and the view keep the geometry
//! of each light's contribution apart from its colour, so a re-light only re-weighs.

use glam::Vec3;
use serde::Serialize;

use crate::rgb::Rgb;

/// glTF's luminous efficacy: photometric units convert to radiometric at 683 lm/W.
pub const LUMENS_PER_WATT: f32 = 683.0;

/// Where a light sends its light from, and how its strength falls off.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum LightShape {
    /// Isotropic from a point.
    Point {
        /// Position.
        position: Vec3,
        /// Distance past which it sends nothing (`f32::INFINITY` for none).
        range: f32,
    },
    /// A point whose intensity falls off between two cones about `direction`, as glTF defines.
    Spot {
        /// Position.
        position: Vec3,
        /// Unit direction of the cone's axis.
        direction: Vec3,
        /// Cosine of the inner cone's half angle (full intensity inside).
        cos_inner: f32,
        /// Cosine of the outer cone's half angle (nothing outside).
        cos_outer: f32,
        /// Distance past which it sends nothing (`f32::INFINITY` for none).
        range: f32,
    },
    /// Parallel light travelling along `direction` from infinitely far.
    Directional {
        /// Unit direction the light travels in.
        direction: Vec3,
    },
    /// The sky's zenith part: a ray leaving the scene in direction `d` sees `max(d.y, 0)` of
    /// this light's colour (glTF's up is +Y).
    SkyZenith,
    /// The sky's horizon part: `1 - max(d.y, 0)` of its colour, so the horizon and everything
    /// below it show the horizon's colour and the sky between is linear in the height.
    SkyHorizon,
}

impl LightShape {
    /// True for the two parts of the sky.
    pub fn is_sky(&self) -> bool {
        matches!(self, LightShape::SkyZenith | LightShape::SkyHorizon)
    }

    /// The weight the sky part gives direction `d` (unit), 0 for other lights.
    pub fn sky_weight(&self, d: Vec3) -> f32 {
        match self {
            LightShape::SkyZenith => d.y.clamp(0.0, 1.0),
            LightShape::SkyHorizon => 1.0 - d.y.clamp(0.0, 1.0),
            _ => 0.0,
        }
    }

    /// For a light at a point or infinitely far: the unit direction from `x` toward it, the
    /// distance to it (infinite for a directional light), and the factor that multiplies the
    /// light's colour to give the irradiance on a surface at `x` facing it (`1 / d²` times the
    /// spot's falloff; 1 for a directional light). `None` for the sky, past the range, or out
    /// of the spot's cone.
    pub fn toward(&self, x: Vec3) -> Option<(Vec3, f32, f32)> {
        match *self {
            LightShape::Point { position, range } => {
                let v = position - x;
                let d2 = v.length_squared();
                let d = d2.sqrt();
                (d > 0.0 && d <= range).then(|| (v / d, d, 1.0 / d2))
            }
            LightShape::Spot { position, direction, cos_inner, cos_outer, range } => {
                let v = position - x;
                let d2 = v.length_squared();
                let d = d2.sqrt();
                if !(d > 0.0 && d <= range) {
                    return None;
                }
                let w = v / d;
                let falloff = spot_falloff(direction.dot(-w), cos_inner, cos_outer);
                (falloff > 0.0).then(|| (w, d, falloff / d2))
            }
            LightShape::Directional { direction } => Some((-direction, f32::INFINITY, 1.0)),
            LightShape::SkyZenith | LightShape::SkyHorizon => None,
        }
    }
}

/// glTF's recommended spot falloff: a smoothed (squared) linear ramp in the cosine between the
/// outer and the inner cone.
pub fn spot_falloff(cos_angle: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let scale = 1.0 / (cos_inner - cos_outer).max(1e-3);
    let t = ((cos_angle - cos_outer) * scale).clamp(0.0, 1.0);
    t * t
}

/// A light that is not a surface.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Light {
    /// The glTF light's name, or "sky_zenith" / "sky_horizon" for the sky's parts.
    pub name: String,
    /// The name of the glTF node that holds it ("" when unnamed or for the sky).
    pub node_name: String,
    /// Position, direction and falloff.
    pub shape: LightShape,
    /// Radiometric strength per channel: W/sr for point and spot lights, W/m² for directional
    /// lights, radiance for the sky.
    pub intensity: Rgb,
}

impl Light {
    /// A uniform sky of radiance `colour` (both parts the same colour).
    pub fn uniform_sky(colour: Rgb) -> [Light; 2] {
        Light::two_colour_sky(colour, colour)
    }

    /// A sky of radiance `zenith` straight up and `horizon` at the horizon and below, linear in
    /// the direction's height between them.
    pub fn two_colour_sky(zenith: Rgb, horizon: Rgb) -> [Light; 2] {
        let part = |name: &str, shape, intensity| Light {
            name: name.into(),
            node_name: String::new(),
            shape,
            intensity,
        };
        [
            part("sky_zenith", LightShape::SkyZenith, zenith),
            part("sky_horizon", LightShape::SkyHorizon, horizon),
        ]
    }
}

/// An environment radiance seen by every ray that leaves the scene (off unless asked for).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Sky {
    /// The same radiance in every direction.
    Uniform(Rgb),
    /// `zenith` straight up, `horizon` at the horizon and below, linear in height between.
    Gradient {
        /// Radiance straight up.
        zenith: Rgb,
        /// Radiance at the horizon and below.
        horizon: Rgb,
    },
}

impl Sky {
    /// The sky as the two lights the scene holds.
    pub fn lights(&self) -> [Light; 2] {
        match *self {
            Sky::Uniform(c) => Light::uniform_sky(c),
            Sky::Gradient { zenith, horizon } => Light::two_colour_sky(zenith, horizon),
        }
    }

    /// Parse `R,G,B` (uniform) or `ZR,ZG,ZB:HR,HG,HB` (zenith and horizon), the CLI's form.
    pub fn parse(s: &str) -> Result<Sky, String> {
        let colour = |t: &str| -> Result<Rgb, String> {
            let c = Rgb::parse(t).map_err(|e| format!("sky {s:?}: {e} (R,G,B or ZR,ZG,ZB:HR,HG,HB)"))?;
            if c.is_finite() && c.min_channel() >= 0.0 {
                Ok(c)
            } else {
                Err(format!("sky {s:?}: radiances must be finite and non-negative"))
            }
        };
        match s.split_once(':') {
            None => Ok(Sky::Uniform(colour(s)?)),
            Some((z, h)) => Ok(Sky::Gradient { zenith: colour(z)?, horizon: colour(h)? }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sky_parses_and_interpolates_by_height() {
        assert!(Sky::parse("1,2").is_err() && Sky::parse("1,x,2").is_err() && Sky::parse("-1,0,0").is_err());
        let sky = Sky::parse("1,1,1:0,0,0").unwrap();
        let [z, h] = sky.lights();
        let at = |d: Vec3| z.intensity * z.shape.sky_weight(d) + h.intensity * h.shape.sky_weight(d);
        assert_eq!(at(Vec3::Y), Rgb::splat(1.0));
        assert_eq!(at(Vec3::X), Rgb::BLACK);
        assert_eq!(at(-Vec3::Y), Rgb::BLACK);
        assert!((at(Vec3::new(1.0, 1.0, 0.0).normalize()).r - 0.5f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn spot_falloff_is_full_inside_and_zero_outside() {
        let (ci, co) = (10f32.to_radians().cos(), 30f32.to_radians().cos());
        assert_eq!(spot_falloff(1.0, ci, co), 1.0);
        assert_eq!(spot_falloff(40f32.to_radians().cos(), ci, co), 0.0);
        let mid = spot_falloff(20f32.to_radians().cos(), ci, co);
        assert!(mid > 0.0 && mid < 1.0, "{mid}");
    }

    #[test]
    fn point_light_falls_off_as_the_inverse_square() {
        let p = LightShape::Point { position: Vec3::new(0.0, 2.0, 0.0), range: f32::INFINITY };
        let (w, d, g) = p.toward(Vec3::ZERO).unwrap();
        assert!((w - Vec3::Y).length() < 1e-6 && (d - 2.0).abs() < 1e-6 && (g - 0.25).abs() < 1e-6);
        let short = LightShape::Point { position: Vec3::new(0.0, 2.0, 0.0), range: 1.0 };
        assert!(short.toward(Vec3::ZERO).is_none());
    }
}
