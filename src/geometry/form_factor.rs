//! Form factors: the paper's differential-area-to-disk estimate (section 4.2) and the exact
//! unoccluded point-to-polygon form factor (Lambert's contour integral).

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use super::PatchGeom;

/// `Fd`: form factor from a differential area at `p` (normal `n`) to a disk of area `area`
/// centred at `c` with normal `nc` facing `p`: `A cos θp cos θc / (π r² + A)`.
/// Bounded by 1 however close the disk is, so touching patches do not blow up.
pub fn form_factor_disk(p: Vec3, n: Vec3, c: Vec3, nc: Vec3, area: f32) -> f32 {
    let d = c - p;
    let r2 = d.length_squared();
    if r2 <= 0.0 {
        return 0.0;
    }
    let r = r2.sqrt();
    let cos_p = n.dot(d) / r;
    let cos_c = -nc.dot(d) / r;
    if cos_p <= 0.0 || cos_c <= 0.0 {
        return 0.0;
    }
    let f = area * cos_p * cos_c / (PI * r2 + area);
    f.min(1.0)
}

/// Exact form factor from a differential area at `p` (normal `n`) to the planar polygon
/// `corners` whose front normal is `nc`, ignoring occlusion. Only the polygon's front emits, and
/// only the part above `p`'s tangent plane counts (the polygon is clipped to it).
pub fn form_factor_point_polygon(p: Vec3, n: Vec3, corners: &[Vec3], nc: Vec3) -> f32 {
    if corners.len() < 3 || nc.dot(p - corners[0]) <= 0.0 {
        return 0.0;
    }
    // Clip against the tangent plane at p (Sutherland-Hodgman, one plane).
    let mut clipped = [Vec3::ZERO; 8];
    let mut m = 0;
    let h = |q: Vec3| n.dot(q - p);
    for i in 0..corners.len() {
        let a = corners[i];
        let b = corners[(i + 1) % corners.len()];
        let (ha, hb) = (h(a), h(b));
        if ha > 0.0 {
            clipped[m] = a;
            m += 1;
        }
        if (ha > 0.0) != (hb > 0.0) {
            let t = ha / (ha - hb);
            clipped[m] = a + (b - a) * t;
            m += 1;
        }
    }
    if m < 3 {
        return 0.0;
    }
    let mut sum = 0.0f32;
    for i in 0..m {
        let a = (clipped[i] - p).normalize_or_zero();
        let b = (clipped[(i + 1) % m] - p).normalize_or_zero();
        let cross = a.cross(b);
        let len = cross.length();
        if len <= 1e-12 {
            continue;
        }
        let angle = atan2_fast(len, a.dot(b));
        sum += angle * n.dot(cross) / len;
    }
    (sum.abs() / (2.0 * PI)).min(1.0)
}

/// Form factor from a differential area at `x` to patch `src`: the exact polygon formula where
/// the patch is near, the disk estimate where it is far enough for the two to agree to 0.1%.
pub fn form_factor_point_patch(x: Vec3, n: Vec3, src: &PatchGeom) -> f32 {
    let d2 = (src.center - x).length_squared();
    if src.radius * src.radius < 2e-3 * d2 {
        form_factor_disk(x, n, src.center, src.normal, src.area)
    } else {
        form_factor_point_polygon(x, n, src.vertices(), src.normal)
    }
}

/// `atan2(y, x)` for `y >= 0` (the angle between two vectors, from the length of their cross
/// product and their dot product), to within 1e-6 rad: an odd polynomial for atan on
/// [0, 1] and the usual octant reductions. The polygon form factor spends most of its time here.
#[inline]
pub fn atan2_fast(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax > ay { (ay, ax) } else { (ax, ay) };
    if hi == 0.0 {
        return 0.0;
    }
    let t = lo / hi;
    let t2 = t * t;
    // Least-squares fit of atan(t) on [0, 1] at Chebyshev nodes: max error 2.7e-7.
    let p = 0.006_842_629_f32;
    let p = p * t2 - 0.033_725_95;
    let p = p * t2 + 0.079_811_22;
    let p = p * t2 - 0.132_475_24;
    let p = p * t2 + 0.198_132_14;
    let p = p * t2 - 0.333_183_03;
    let p = p * t2 + 0.999_996_6;
    let mut r = p * t;
    if ay > ax {
        r = std::f32::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    r
}

/// `F_ji`: the form factor from patch `j` to patch `i`, unoccluded, as the average over `j` of
/// the exact point-to-polygon form factor at a few quadrature points (2x2 Gauss points on a
/// quad, the three-point rule on a triangle). Averaging over the receiver keeps the sum over a
/// patch's links equal, on the average, to what the patch sees, however coarse the link.
/// Returns `(mean, spread)`: the spread (max - min over the points) measures how much the form
/// factor varies across `j`, which is what a constant-radiance element cannot represent.
pub fn patch_form_factor(j: &PatchGeom, i: &PatchGeom) -> (f32, f32) {
    let ci = i.vertices();
    let f = |uv: Vec2| form_factor_point_polygon(j.point(uv), j.normal, ci, i.normal);
    let (a, b) = (0.5 - 0.5 / 3f32.sqrt(), 0.5 + 0.5 / 3f32.sqrt());
    let quad = [Vec2::new(a, a), Vec2::new(b, a), Vec2::new(a, b), Vec2::new(b, b)];
    let tri =
        [Vec2::new(1.0 / 6.0, 1.0 / 6.0), Vec2::new(2.0 / 3.0, 1.0 / 6.0), Vec2::new(1.0 / 6.0, 2.0 / 3.0)];
    let pts: &[Vec2] = if j.triangle { &tri } else { &quad };
    let (mut sum, mut lo, mut hi) = (0.0f32, f32::INFINITY, 0.0f32);
    for &p in pts {
        let v = f(p);
        sum += v;
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (sum / pts.len() as f32, hi - lo)
}

/// The geometric size of an interaction for its error estimate: the larger of the two disk
/// form factors, so that a large receiver near a small source counts as coarse too.
pub fn pair_disk_form_factor(i: &PatchGeom, j: &PatchGeom) -> f32 {
    let ji = form_factor_disk(j.center, j.normal, i.center, i.normal, i.area);
    let ij = form_factor_disk(i.center, i.normal, j.center, j.normal, j.area);
    ji.max(ij)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Analytic form factor between two directly opposed unit... parallel rectangles
    /// (Howell's catalogue, C-11): a × b rectangles a distance c apart.
    pub(crate) fn parallel_rectangles(a: f64, b: f64, c: f64) -> f64 {
        let x = a / c;
        let y = b / c;
        let t1 = ((1.0 + x * x) * (1.0 + y * y) / (1.0 + x * x + y * y)).sqrt().ln();
        let t2 = x * (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan();
        let t3 = y * (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan();
        let t4 = x * x.atan() + y * y.atan();
        2.0 / (std::f64::consts::PI * x * y) * (t1 + t2 + t3 - t4)
    }

    #[test]
    fn point_to_square_above_centre_matches_closed_form() {
        // Unit square at height h above a differential area at its centre:
        // F = (2/π) * (a/√(a²+h²))·atan(a/√(a²+h²)) with a = 1/2 ... per side symmetry:
        // F = 4 * (1/(2π)) * (x/√(1+x²) atan(y/√(1+x²)) + y/√(1+y²) atan(x/√(1+y²))) for the
        // corner formula with x = y = a/h.
        let h = 0.7f32;
        let sq = [
            Vec3::new(-0.5, -0.5, h),
            Vec3::new(-0.5, 0.5, h),
            Vec3::new(0.5, 0.5, h),
            Vec3::new(0.5, -0.5, h),
        ];
        let f = form_factor_point_polygon(Vec3::ZERO, Vec3::Z, &sq, -Vec3::Z);
        let x = 0.5 / h as f64;
        let corner = 1.0 / (2.0 * std::f64::consts::PI)
            * (2.0 * x / (1.0 + x * x).sqrt() * (x / (1.0 + x * x).sqrt()).atan());
        assert!((f as f64 - 4.0 * corner).abs() < 1e-5, "{f} vs {}", 4.0 * corner);
    }

    #[test]
    fn fast_atan2_matches_the_library() {
        let mut worst = 0.0f32;
        for i in 0..=2000 {
            let a = std::f32::consts::PI * i as f32 / 2000.0;
            let (y, x) = (a.sin().abs(), a.cos());
            worst = worst.max((atan2_fast(y, x) - y.atan2(x)).abs());
        }
        assert!(worst < 1e-6, "worst {worst}");
    }

    #[test]
    fn back_of_a_polygon_sends_nothing() {
        let sq = [
            Vec3::new(-1.0, -1.0, 1.0),
            Vec3::new(1.0, -1.0, 1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(-1.0, 1.0, 1.0),
        ];
        assert_eq!(form_factor_point_polygon(Vec3::ZERO, Vec3::Z, &sq, Vec3::Z), 0.0);
        assert!(form_factor_point_polygon(Vec3::ZERO, Vec3::Z, &sq, -Vec3::Z) > 0.0);
    }

    #[test]
    fn disk_estimate_is_bounded_when_touching() {
        let f = form_factor_disk(Vec3::ZERO, Vec3::Z, Vec3::new(0.0, 0.0, 1e-9), -Vec3::Z, 1.0);
        assert!(f <= 1.0 && f > 0.99);
    }

    #[test]
    fn parallel_formula_sanity() {
        // Tabulated: unit squares one unit apart, F = 0.1998.
        assert!((parallel_rectangles(1.0, 1.0, 1.0) - 0.19982).abs() < 1e-4);
    }
}
