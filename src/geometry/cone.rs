//! Bounding cones between bounding spheres (appendix, Figure 4).

use std::f32::consts::PI;

use glam::Vec3;

/// A cone of directions: unit axis and half-angle (π: every direction).
#[derive(Clone, Copy, Debug)]
pub struct Cone {
    /// Unit axis.
    pub axis: Vec3,
    /// Half-angle in radians, in [0, π].
    pub half_angle: f32,
}

/// The cone of all directions `p_to - p_from` for points in the sphere `(c_from, r_from)` and
/// the sphere `(c_to, r_to)`: the tangent cone around `c_to - c_from`, whole when the spheres
/// meet.
pub fn sphere_cone(c_from: Vec3, r_from: f32, c_to: Vec3, r_to: f32) -> Cone {
    let d = c_to - c_from;
    let len = d.length();
    let axis = if len > 0.0 { d / len } else { Vec3::Z };
    let r = r_from + r_to;
    let half_angle = if len <= r { PI } else { (r / len).asin() };
    Cone { axis, half_angle }
}

/// Range `[lo, hi]` of the angle between `normal` and directions in `cone`.
pub fn angle_range(normal: Vec3, cone: &Cone) -> (f32, f32) {
    let a = normal.dot(cone.axis).clamp(-1.0, 1.0).acos();
    ((a - cone.half_angle).max(0.0), (a + cone.half_angle).min(PI))
}
