//! Directions toward a planar polygon drawn uniformly over the solid angle it subtends (Arvo,
//! "Stratified sampling of spherical triangles", SIGGRAPH 1995): the way to integrate over a
//! polygon that touches the point, where sampling its area puts a `1/r²` singularity into every
//! estimate.

use glam::DVec3;
use glam::{Vec2, Vec3};

/// One spherical triangle, set up for drawing directions: its corners as unit vectors from the
/// viewpoint, the angle at `a`, and its solid angle.
#[derive(Clone, Copy, Debug)]
struct Triangle {
    a: DVec3,
    b: DVec3,
    c: DVec3,
    alpha: f64,
    omega: f64,
}

impl Triangle {
    fn new(a: DVec3, b: DVec3, c: DVec3) -> Option<Triangle> {
        let angle = |p: DVec3, q: DVec3, r: DVec3| {
            let (u, v) = ((q - p * p.dot(q)).normalize_or_zero(), (r - p * p.dot(r)).normalize_or_zero());
            u.dot(v).clamp(-1.0, 1.0).acos()
        };
        // The solid angle by Van Oosterom and Strackee, which keeps its precision for small
        // triangles where the angle excess α + β + γ - π cancels.
        let num = a.dot(b.cross(c)).abs();
        let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
        let omega = 2.0 * num.atan2(den);
        (omega > 1e-12 && omega.is_finite()).then(|| Triangle { a, b, c, alpha: angle(a, b, c), omega })
    }

    /// The direction for `u` in the unit square: area preserving, so strata stay strata.
    fn sample(&self, u: (f64, f64)) -> DVec3 {
        let (a, b, c) = (self.a, self.b, self.c);
        let area = u.0 * self.omega;
        let (s, t) = (area - self.alpha).sin_cos();
        let (sa, ca) = self.alpha.sin_cos();
        let cos_c = a.dot(b);
        let (uu, vv) = (t - ca, s + sa * cos_c);
        let den = (vv * s + uu * t) * sa;
        let q = if den.abs() > 1e-300 { (((vv * t - uu * s) * ca - vv) / den).clamp(-1.0, 1.0) } else { 1.0 };
        let c_hat = a * q + (c - a * a.dot(c)).normalize_or_zero() * (1.0 - q * q).max(0.0).sqrt();
        let z = 1.0 - u.1 * (1.0 - c_hat.dot(b));
        (b * z + (c_hat - b * c_hat.dot(b)).normalize_or_zero() * (1.0 - z * z).max(0.0).sqrt())
            .normalize_or_zero()
    }
}

/// A planar triangle or convex quad (a patch) seen from a point, as a fan of one or two
/// spherical triangles: built per point of a triple's estimate, so it holds them inline.
#[derive(Clone, Copy, Debug)]
pub struct SphericalPolygon {
    triangles: [Option<Triangle>; 2],
    /// The solid angle of the first triangle, and of both.
    first: f64,
    total: f64,
}

impl SphericalPolygon {
    /// The triangle or quad `corners` seen from `p`; `None` where it subtends no solid angle
    /// (seen edge-on or from its plane) or has more than four corners.
    pub fn new(p: Vec3, corners: &[Vec3]) -> Option<SphericalPolygon> {
        if !(3..=4).contains(&corners.len()) {
            return None;
        }
        let dir = |q: Vec3| (q.as_dvec3() - p.as_dvec3()).normalize_or_zero();
        let fan = |k: usize| {
            corners.get(k + 1).and_then(|&c| Triangle::new(dir(corners[0]), dir(corners[k]), dir(c)))
        };
        let triangles = [fan(1), fan(2)];
        let first = triangles[0].map_or(0.0, |t| t.omega);
        let total = first + triangles[1].map_or(0.0, |t| t.omega);
        (total > 1e-12).then_some(SphericalPolygon { triangles, first, total })
    }

    /// The solid angle, in steradians.
    pub fn solid_angle(&self) -> f32 {
        self.total as f32
    }

    /// A unit direction into the polygon for `u` in the unit square, with density
    /// `1 / solid_angle` over directions.
    pub fn sample(&self, u: Vec2) -> Vec3 {
        let x = f64::from(u.x) * self.total;
        let (t, lo, width) = match self.triangles {
            [Some(_), Some(b)] if x >= self.first => (b, self.first, b.omega),
            [Some(a), _] => (a, 0.0, a.omega),
            [_, Some(b)] => (b, 0.0, b.omega),
            [None, None] => return Vec3::ZERO,
        };
        let ux = ((x - lo) / width.max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
        t.sample((ux, f64::from(u.y))).as_vec3()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::form_factor::form_factor_point_polygon;
    use std::f32::consts::PI;

    /// A square of side 2 in the plane z = 1, centred over the origin, seen from below.
    fn square() -> [Vec3; 4] {
        [
            Vec3::new(-1.0, -1.0, 1.0),
            Vec3::new(1.0, -1.0, 1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(-1.0, 1.0, 1.0),
        ]
    }

    #[test]
    fn the_solid_angle_of_a_square_is_the_closed_form() {
        // A square of side 2a at distance d: 4 asin(a² / (a² + d²)).
        let sp = SphericalPolygon::new(Vec3::ZERO, &square()).expect("the square is seen");
        let exact = 4.0 * (1.0f32 / 2.0).asin();
        assert!((sp.solid_angle() - exact).abs() < 1e-5, "{} against {exact}", sp.solid_angle());
    }

    #[test]
    fn directions_land_on_the_polygon_and_integrate_its_form_factor() {
        // Every direction meets the square, and the mean of cos θ times the solid angle over a
        // stratified grid is π times the exact point-to-polygon form factor.
        let corners = square();
        let p = Vec3::new(0.7, -0.4, 0.05);
        let sp = SphericalPolygon::new(p, &corners).expect("the square is seen");
        let side = 64;
        let mut sum = 0.0f64;
        for a in 0..side * side {
            let u =
                Vec2::new(((a % side) as f32 + 0.5) / side as f32, ((a / side) as f32 + 0.5) / side as f32);
            let d = sp.sample(u);
            let t = (1.0 - p.z) / d.z;
            let hit = p + d * t;
            assert!(
                d.z > 0.0 && hit.x.abs() <= 1.0 + 1e-3 && hit.y.abs() <= 1.0 + 1e-3,
                "{d:?} meets {hit:?}"
            );
            sum += f64::from(d.z);
        }
        let estimate = sum as f32 / (side * side) as f32 * sp.solid_angle();
        let exact = PI * form_factor_point_polygon(p, Vec3::Z, &corners, -Vec3::Z);
        assert!((estimate - exact).abs() < 2e-3 * exact, "{estimate} against {exact}");
    }

    #[test]
    fn a_polygon_seen_edge_on_subtends_nothing() {
        assert!(SphericalPolygon::new(Vec3::new(3.0, 0.0, 1.0), &square()).is_none());
    }
}
