//! The paper's reflection model (section 4.1): `fr = ρd/π + ρs fg(α)`, with
//! `fg = (α+2)/(8π) cos^α θm / (cos θi cos θr) sh(θi, θr)` (Blinn's facet distribution in a
//! simplified Torrance-Sparrow lobe) and `sh` clamping to 0 past a horizon bound.
//! Also: directional albedo for the importer's energy check, and band limiting (section 4.3).

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

/// The glossy lobe `fg` of section 4.1 for unit directions `wi` (towards the light) and `wr`
/// (towards the viewer) about unit normal `n`; zero past `theta_bound` or below the horizon.
pub fn glossy_lobe(n: Vec3, wi: Vec3, wr: Vec3, exponent: f32, theta_bound: f32) -> f32 {
    let ci = n.dot(wi);
    let cr = n.dot(wr);
    let cb = theta_bound.cos();
    if ci <= cb.max(0.0) || cr <= cb.max(0.0) {
        return 0.0;
    }
    let h = (wi + wr).normalize_or_zero();
    let cm = n.dot(h).max(0.0);
    (exponent + 2.0) / (8.0 * PI) * lobe_power(cm, exponent) / (ci * cr)
}

/// `c^α` for `c` in `[0, 1]` and `α ≥ 0`, zero without calling `powf` where it is below what
/// `f32` holds: `ln c ≤ c - 1`, so `α (1 - c) > 104` puts `c^α` under `e^-104`, past the
/// smallest subnormal. A sharp lobe's far side (most directions at α in the thousands) costs
/// `powf` its slow underflow path otherwise.
pub fn lobe_power(c: f32, alpha: f32) -> f32 {
    if alpha * (1.0 - c) > 104.0 {
        0.0
    } else {
        c.powf(alpha)
    }
}

/// The Blinn half-vector distribution `(α + 1) / 2π cos^α θm` about normal `n` (in the frame
/// `t, b, n`): how the glossy lobe is importance sampled.
pub struct HalfVectorLobe {
    n: Vec3,
    t: Vec3,
    b: Vec3,
    alpha: f32,
}

impl HalfVectorLobe {
    /// The distribution about unit normal `n`, with tangents `t` and `b`, of exponent `alpha`.
    pub fn new(n: Vec3, (t, b): (Vec3, Vec3), alpha: f32) -> HalfVectorLobe {
        HalfVectorLobe { n, t, b, alpha: alpha.max(0.0) }
    }

    /// Direction `w` reflected about the half vector drawn for `u` (uniform in the unit
    /// square), and the density of the reflected direction; `None` where that half vector
    /// faces away from `w`.
    pub fn reflect(&self, w: Vec3, u: Vec2) -> Option<(Vec3, f32)> {
        let (h, cos_m) = self.half_vector(u);
        let c = w.dot(h);
        (c > 0.0).then(|| (2.0 * c * h - w, self.density(cos_m, c)))
    }

    /// Direction `w` reflected about the half vector drawn for `u`, with what
    /// [`Self::lobe_cos_and_pdf`] gives for it: the half vector's `cos^α θm` is `u.x / cos θm`
    /// by construction, so no power beyond the draw's own.
    pub fn reflect_with_lobe(&self, w: Vec3, u: Vec2, cos_bound: f32) -> Option<(Vec3, f32, f32)> {
        let (h, cos_m) = self.half_vector(u);
        let c = w.dot(h);
        if c <= 0.0 || cos_m <= 0.0 {
            return None;
        }
        let wo = 2.0 * c * h - w;
        let p = u.x / cos_m;
        let pdf = (self.alpha + 1.0) / (2.0 * PI) * p / (4.0 * c);
        let (ci, co, cb) = (self.n.dot(w), self.n.dot(wo), cos_bound.max(0.0));
        let lobe = if ci <= cb || co <= cb { 0.0 } else { (self.alpha + 2.0) / (8.0 * PI) * p / ci };
        Some((wo, lobe, pdf))
    }

    /// The half vector drawn for `u`, and its cosine to the normal.
    fn half_vector(&self, u: Vec2) -> (Vec3, f32) {
        let cos_m = u.x.powf(1.0 / (self.alpha + 1.0));
        let sin_m = (1.0 - cos_m * cos_m).max(0.0).sqrt();
        let phi = 2.0 * PI * u.y;
        let h = (self.t * (sin_m * phi.cos()) + self.b * (sin_m * phi.sin()) + self.n * cos_m)
            .normalize_or_zero();
        (h, cos_m)
    }

    /// `fg(wi, wo) cos θo` of this exponent with lobes cut at `cos_bound` (as [`glossy_lobe`]
    /// with `theta_bound`), and the density of `wo` drawn for `wi` ([`Self::pdf`]): both are
    /// the half vector's `cos^α θm` scaled, so a sampler weighing the lobe against another
    /// strategy pays one power for the two.
    pub fn lobe_cos_and_pdf(&self, wi: Vec3, wo: Vec3, cos_bound: f32) -> (f32, f32) {
        let h = (wi + wo).normalize_or_zero();
        let c = wi.dot(h);
        let (ci, co) = (self.n.dot(wi), self.n.dot(wo));
        let p = lobe_power(self.n.dot(h).max(0.0), self.alpha);
        let pdf = if c > 0.0 { (self.alpha + 1.0) / (2.0 * PI) * p / (4.0 * c) } else { 0.0 };
        let cb = cos_bound.max(0.0);
        let lobe = if ci <= cb || co <= cb { 0.0 } else { (self.alpha + 2.0) / (8.0 * PI) * p / ci };
        (lobe, pdf)
    }

    /// The density of reflected direction `wo` for direction `w`.
    pub fn pdf(&self, w: Vec3, wo: Vec3) -> f32 {
        let h = (w + wo).normalize_or_zero();
        let c = w.dot(h);
        if c <= 0.0 {
            0.0
        } else {
            self.density(self.n.dot(h).max(0.0), c)
        }
    }

    /// `(α + 1) / 2π cos^α θm / (4 w·h)`: the half vector's density over the reflection's
    /// Jacobian.
    fn density(&self, cos_m: f32, w_dot_h: f32) -> f32 {
        (self.alpha + 1.0) / (2.0 * PI) * lobe_power(cos_m, self.alpha) / (4.0 * w_dot_h)
    }
}

/// Directional albedo of `fg` alone, `∫ fg(θi, wr) cos θr dwr`, for incidence `theta_i`.
///
/// Integrates over the half vector with the substitution `u = cos^(α+1) θm`, which puts the
/// quadrature points where the lobe is, so the same grid serves α = 1 and α = 10^6.
pub fn glossy_albedo(theta_i: f32, exponent: f32, theta_bound: f32) -> f32 {
    if theta_i >= theta_bound || theta_i >= 0.5 * PI {
        return 0.0;
    }
    let (n_u, n_phi) = (96usize, 192usize);
    let wi = Vec3::new(theta_i.sin(), 0.0, theta_i.cos());
    let cb = theta_bound.cos().max(0.0);
    let mut sum = 0.0f64;
    for a in 0..n_u {
        let u = (a as f32 + 0.5) / n_u as f32;
        let cm = u.powf(1.0 / (exponent + 1.0));
        let sm = (1.0 - cm * cm).max(0.0).sqrt();
        for b in 0..n_phi {
            let phi = 2.0 * PI * (b as f32 + 0.5) / n_phi as f32;
            let m = Vec3::new(sm * phi.cos(), sm * phi.sin(), cm);
            let im = wi.dot(m);
            if im <= 0.0 {
                continue;
            }
            let wr = 2.0 * im * m - wi;
            if wr.z <= cb {
                continue;
            }
            sum += im as f64;
        }
    }
    // ∫ cos^α θm g dωm = (1/(α+1)) ∫∫ g du dφ, and dωr = 4 (wi·m) dωm.
    let integral = sum as f32 * (2.0 * PI / n_phi as f32) / n_u as f32 / (exponent + 1.0);
    (exponent + 2.0) / (8.0 * PI * theta_i.cos()) * 4.0 * integral
}

/// The largest directional albedo of `fg` over incidence angles up to the horizon bound.
pub fn max_glossy_albedo(exponent: f32, theta_bound: f32) -> f32 {
    let top = theta_bound.min(0.5 * PI);
    let steps = 120;
    (0..steps)
        .map(|s| {
            // Denser towards grazing, where the lobe's albedo peaks.
            let t = 1.0 - (1.0 - s as f32 / steps as f32).powi(2);
            glossy_albedo(t * top * 0.9999, exponent, theta_bound)
        })
        .fold(0.0, f32::max)
}

/// Band limiting (section 4.3): the exponent that spreads the lobe over a cone of half-angle
/// `cone` (the lobe falls to half at the cone's edge), never sharper than `exponent`.
/// The lobe's own `(α+2)/8π` factor renormalises it, so blurring does not amplify.
pub fn band_limited_exponent(exponent: f32, cone: f32) -> f32 {
    if cone <= 0.0 {
        return exponent;
    }
    if cone >= 0.5 * PI {
        return exponent.min(1.0);
    }
    let alpha_cone = 0.5f32.ln() / cone.cos().ln();
    exponent.min(alpha_cone.max(1.0))
}

/// Interval of a quantity over a cone: `(min, max)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub min: f32,
    /// Upper end.
    pub max: f32,
}

impl Interval {
    /// Half the width: the paper's error of a midpoint estimate.
    pub fn half_width(self) -> f32 {
        0.5 * (self.max - self.min)
    }
}

/// The range of `sec θ` for angles to the normal in `[theta_lo, theta_hi]`, clipped to the
/// horizon bound (past it `sh` is zero, so larger secants never weigh). `None` when the whole
/// range lies past the bound: no light is carried.
pub fn secant_range(theta_lo: f32, theta_hi: f32, theta_bound: f32) -> Option<Interval> {
    if theta_lo >= theta_bound {
        return None;
    }
    let hi = theta_hi.min(theta_bound);
    Some(Interval { min: 1.0 / theta_lo.max(0.0).cos(), max: 1.0 / hi.cos() })
}

/// The range of `cos^α θm` for `θm` in `[theta_lo, theta_hi]`.
pub fn facet_range(theta_lo: f32, theta_hi: f32, exponent: f32) -> Interval {
    let c = |t: f32| if t >= 0.5 * PI { 0.0 } else { t.max(0.0).cos().powf(exponent) };
    Interval { min: c(theta_hi), max: c(theta_lo) }
}

/// Half-angle bound of the half-vector cone (appendix):
/// `γm ≤ arcsin((sin(γi/2) + sin(γr/2)) / (wi·wm))`; where that passes 1 (cones as wide as
/// spheres that meet) it bounds nothing and the cone is every direction, `π`.
pub fn half_vector_cone(gamma_i: f32, gamma_r: f32, wi_dot_wm: f32) -> f32 {
    if wi_dot_wm <= 0.0 {
        return PI;
    }
    let s = ((0.5 * gamma_i.min(PI)).sin() + (0.5 * gamma_r.min(PI)).sin()) / wi_dot_wm;
    if s >= 1.0 {
        return PI;
    }
    s.max(0.0).asin()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawn_reflection_carries_the_lobe_and_density_evaluated_for_it() {
        let n = Vec3::new(0.3, 0.9, -0.2).normalize();
        let t = n.any_orthonormal_vector();
        let wi = (n + Vec3::new(0.6, -0.1, 0.4)).normalize();
        let cb = 85f32.to_radians().cos();
        let mut rng = crate::sampling::Rng::new(11);
        let mut drawn = 0;
        for alpha in [0.0f32, 1.0, 25.0, 600.0, 1e4] {
            let lobe = HalfVectorLobe::new(n, (t, n.cross(t)), alpha);
            for _ in 0..500 {
                let u = Vec2::new(rng.next_f32(), rng.next_f32());
                let Some((wo, f, pdf)) = lobe.reflect_with_lobe(wi, u, cb) else { continue };
                // Where the half vector nearly grazes `wi`, `wo` nearly opposes it and the
                // evaluation's own `normalize(wi + wo)` loses the digits: compare elsewhere.
                if (wi + wo).length() < 0.2 {
                    continue;
                }
                drawn += 1;
                let (f_eval, pdf_eval) = lobe.lobe_cos_and_pdf(wi, wo, cb);
                // cos^α θm carries α times the cosine's rounding either way.
                let tol = 1e-3 + 4.0 * alpha * f32::EPSILON;
                let close = |a: f32, b: f32| (a - b).abs() <= tol * b.abs().max(1e-30);
                assert!(close(f, f_eval), "α = {alpha}: lobe {f} against {f_eval}");
                assert!(close(pdf, pdf_eval), "α = {alpha}: density {pdf} against {pdf_eval}");
            }
        }
        assert!(drawn > 2000, "{drawn} reflections drawn");
    }

    #[test]
    fn the_cut_lobe_power_drops_only_what_f32_cannot_hold() {
        let mut underflows = 0;
        for a in [0.0f32, 0.5, 1.0, 25.0, 104.0, 105.0, 600.0, 1e4, 1e6] {
            for s in 0..=4000 {
                let c = s as f32 / 4000.0;
                let (fast, full) = (lobe_power(c, a), c.powf(a));
                if c > 0.0 && full < f32::MIN_POSITIVE {
                    underflows += 1;
                }
                if fast != full {
                    assert!(fast == 0.0 && full < f32::MIN_POSITIVE, "{c}^{a}: {fast} against {full}");
                }
            }
        }
        assert!(underflows > 1000, "{underflows} powers underflow: the grid misses the cut");
    }

    #[test]
    fn albedo_matches_design_figures() {
        // docs/CONTRACTS.md, "Energy of the glossy lobe": about 1.26 at α = 25, θ = 84° with the
        // 85° bound; up to 3.9 at α = 1.
        let b = 85f32.to_radians();
        let a25 = glossy_albedo(84f32.to_radians(), 25.0, b);
        assert!((a25 - 1.26).abs() < 0.05, "albedo(α=25, 84°) = {a25}");
        let a1 = max_glossy_albedo(1.0, b);
        assert!((a1 - 3.9).abs() < 0.3, "max albedo(α=1) = {a1}");
    }

    #[test]
    fn albedo_at_normal_incidence_is_about_one_for_sharp_lobes() {
        // Away from grazing the normalised Blinn lobe reflects nearly all it receives.
        let a = glossy_albedo(0.0, 1000.0, 85f32.to_radians());
        assert!((a - 1.0).abs() < 0.03, "albedo = {a}");
    }

    #[test]
    fn band_limiting_never_sharpens() {
        for &a in &[1.0, 25.0, 1e6] {
            for &c in &[0.0, 0.01, 0.3, 1.5, 3.0] {
                assert!(band_limited_exponent(a, c) <= a);
            }
        }
        assert!(band_limited_exponent(1e6, 0.05) < 1e3);
    }

    #[test]
    fn the_fused_lobe_and_density_are_the_lobe_times_its_cosine_and_the_sampling_density() {
        let n = Vec3::Z;
        let half = |alpha| HalfVectorLobe::new(n, (Vec3::X, Vec3::Y), alpha);
        let bound = 85f32.to_radians();
        let dir =
            |theta: f32, phi: f32| Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * a.abs().max(b.abs()).max(1e-30);
        for alpha in [0.0f32, 1.0, 25.0, 300.0, 1e4] {
            for (ti, pi, to, po) in
                [(0.3, 0.0, 0.35, 3.1), (1.2, 0.5, 0.2, 2.0), (0.1, 1.0, 1.5, 4.0), (1.52, 0.0, 0.1, 3.0)]
            {
                let (wi, wo) = (dir(ti, pi), dir(to, po));
                let (lobe, pdf) = half(alpha).lobe_cos_and_pdf(wi, wo, bound.cos());
                let want = glossy_lobe(n, wi, wo, alpha, bound) * n.dot(wo).max(0.0);
                assert!(close(lobe, want), "α = {alpha}, θi = {ti}, θo = {to}: {lobe} against {want}");
                let want = half(alpha).pdf(wi, wo);
                assert!(close(pdf, want), "α = {alpha}, θi = {ti}, θo = {to}: density {pdf} against {want}");
            }
        }
    }
}
