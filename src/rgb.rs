//! Linear RGB radiance and reflectance triples.

use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Sub};

use serde::{Deserialize, Serialize};

/// A linear RGB triple: radiance (W sr^-1 m^-2 per channel) or a reflectance in [0, 1].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Rgb {
    /// Red channel.
    pub r: f32,
    /// Green channel.
    pub g: f32,
    /// Blue channel.
    pub b: f32,
}

impl Rgb {
    /// Black: no radiance, no reflectance.
    pub const BLACK: Rgb = Rgb::new(0.0, 0.0, 0.0);

    /// A triple from its three channels.
    pub const fn new(r: f32, g: f32, b: f32) -> Self {
        Rgb { r, g, b }
    }

    /// The same value in every channel.
    pub const fn splat(v: f32) -> Self {
        Rgb { r: v, g: v, b: v }
    }

    /// From an `[r, g, b]` array.
    pub fn from_array(a: [f32; 3]) -> Self {
        Rgb::new(a[0], a[1], a[2])
    }

    /// As an `[r, g, b]` array.
    pub fn to_array(self) -> [f32; 3] {
        [self.r, self.g, self.b]
    }

    /// The smallest channel.
    pub fn min_channel(self) -> f32 {
        self.r.min(self.g).min(self.b)
    }

    /// The largest channel.
    pub fn max_channel(self) -> f32 {
        self.r.max(self.g).max(self.b)
    }

    /// Mean of the three channels.
    pub fn mean(self) -> f32 {
        (self.r + self.g + self.b) / 3.0
    }

    /// Rec. 709 luminance.
    pub fn luminance(self) -> f32 {
        0.2126 * self.r + 0.7152 * self.g + 0.0722 * self.b
    }

    /// True when every channel is zero.
    pub fn is_black(self) -> bool {
        self.r == 0.0 && self.g == 0.0 && self.b == 0.0
    }

    /// Negative channels raised to zero, a NaN kept: a rounding's undershoot is no light, but
    /// a NaN is a bug the image statistics must see, not a black pixel.
    pub fn non_negative(self) -> Rgb {
        let up = |v: f32| if v < 0.0 { 0.0 } else { v };
        Rgb::new(up(self.r), up(self.g), up(self.b))
    }

    /// True when every channel is finite.
    pub fn is_finite(self) -> bool {
        self.r.is_finite() && self.g.is_finite() && self.b.is_finite()
    }

    /// Channel-wise minimum with a scalar.
    pub fn min_scalar(self, v: f32) -> Self {
        Rgb::new(self.r.min(v), self.g.min(v), self.b.min(v))
    }

    /// Sum of the absolute channel values.
    pub fn abs_sum(self) -> f32 {
        self.r.abs() + self.g.abs() + self.b.abs()
    }

    /// `self / by` per channel, 1 in a channel where `by` is not positive.
    pub fn ratio(self, by: Rgb) -> Rgb {
        let f = |x: f32, m: f32| if m > 0.0 { x / m } else { 1.0 };
        Rgb::new(f(self.r, by.r), f(self.g, by.g), f(self.b, by.b))
    }

    /// Three comma-separated numbers, `R,G,B` (their range is the caller's to check).
    pub fn parse(s: &str) -> Result<Rgb, String> {
        let v: Vec<f32> = s
            .split(',')
            .map(|x| x.trim().parse::<f32>().map_err(|_| format!("{x:?} is not a number")))
            .collect::<Result<_, _>>()?;
        match v[..] {
            [r, g, b] => Ok(Rgb::new(r, g, b)),
            _ => Err(format!("expected three numbers R,G,B, got {s:?}")),
        }
    }
}

impl Add for Rgb {
    type Output = Rgb;
    fn add(self, o: Rgb) -> Rgb {
        Rgb::new(self.r + o.r, self.g + o.g, self.b + o.b)
    }
}

impl AddAssign for Rgb {
    fn add_assign(&mut self, o: Rgb) {
        *self = *self + o;
    }
}

impl Sub for Rgb {
    type Output = Rgb;
    fn sub(self, o: Rgb) -> Rgb {
        Rgb::new(self.r - o.r, self.g - o.g, self.b - o.b)
    }
}

impl Mul for Rgb {
    type Output = Rgb;
    fn mul(self, o: Rgb) -> Rgb {
        Rgb::new(self.r * o.r, self.g * o.g, self.b * o.b)
    }
}

impl Mul<f32> for Rgb {
    type Output = Rgb;
    fn mul(self, s: f32) -> Rgb {
        Rgb::new(self.r * s, self.g * s, self.b * s)
    }
}

impl MulAssign<f32> for Rgb {
    fn mul_assign(&mut self, s: f32) {
        *self = *self * s;
    }
}

impl Div<f32> for Rgb {
    type Output = Rgb;
    fn div(self, s: f32) -> Rgb {
        Rgb::new(self.r / s, self.g / s, self.b / s)
    }
}

impl Sum for Rgb {
    fn sum<I: Iterator<Item = Rgb>>(iter: I) -> Rgb {
        iter.fold(Rgb::BLACK, |a, b| a + b)
    }
}
