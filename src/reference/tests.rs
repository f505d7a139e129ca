use super::*;
use crate::brdf::{glossy_albedo, glossy_lobe};
use crate::scene::Material;

fn glossy(specular: f32, diffuse: f32, exponent: f32) -> Material {
    Material {
        name: String::new(),
        diffuse: Rgb::splat(diffuse),
        specular: Rgb::splat(specular),
        exponent,
        theta_bound: 85f32.to_radians(),
        base_texture: None,
        emissive_texture: None,
    }
}

fn dir(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
}

#[test]
fn double_precision_lobe_matches_the_brdf_module() {
    let n = DVec3::Z;
    for &alpha in &[1.0f32, 25.0, 400.0] {
        let bsdf = Bsdf::new(&glossy(1.0, 0.0, alpha)).unwrap();
        let mut rng = Rng::new(5);
        for _ in 0..2000 {
            let wo = dir(1.5 * f64::from(rng.next_f32()), 6.3 * f64::from(rng.next_f32()));
            let wi = dir(1.5 * f64::from(rng.next_f32()), 6.3 * f64::from(rng.next_f32()));
            let (f, _) = bsdf.eval(n, wo, wi);
            let g = glossy_lobe(Vec3::Z, wi.as_vec3(), wo.as_vec3(), alpha, 85f32.to_radians());
            // Single precision against double: a relative 1e-3 (α = 400 amplifies the
            // rounding of cos θm by α).
            assert!((f.r - g).abs() <= 1e-3 * g.max(1e-3), "α {alpha}: {} vs {g}", f.r);
        }
    }
}

/// Albedo by BRDF sampling, `E[fr cos / pdf]`, for incidence `theta`.
fn sampled_albedo(bsdf: &Bsdf, theta: f64, samples: u32) -> f64 {
    let n = DVec3::Z;
    let wo = dir(theta, 0.3);
    let mut rng = Rng::new(11);
    let mut sum = 0.0;
    for _ in 0..samples {
        if let Some(wi) = bsdf.sample(n, wo, &mut rng) {
            let (f, pdf) = bsdf.eval(n, wo, wi);
            assert!(pdf > 0.0 && pdf.is_finite());
            sum += f64::from(f.r) * n.dot(wi) / pdf;
        }
    }
    sum / f64::from(samples)
}

#[test]
fn sampling_weights_reproduce_the_directional_albedo() {
    let b = 85f32.to_radians();
    for &(alpha, theta) in &[(25.0f32, 0.5f64), (25.0, 1.4), (1.0, 1.0), (1e4, 0.2)] {
        let bsdf = Bsdf::new(&glossy(0.5, 0.5, alpha)).unwrap();
        let got = sampled_albedo(&bsdf, theta, 200_000);
        let want = 0.5 + 0.5 * f64::from(glossy_albedo(theta as f32, alpha, b));
        // 2 * 10^5 samples of a weight within [0, 2]: standard error below 0.003;
        // the quadrature of glossy_albedo is good to about 1%.
        assert!((got - want).abs() < 0.015 * want + 0.01, "α {alpha} θ {theta}: {got} vs {want}");
    }
}

#[test]
fn points_on_a_trapezoid_are_uniform() {
    // Bilinear parameters would crowd the short side; area-uniform points put a fraction
    // of them in the left half (x < 1) equal to that half's share of the area.
    let corners = [Vec3::ZERO, Vec3::new(2.0, 0.0, 0.0), Vec3::new(1.5, 1.0, 0.0), Vec3::new(0.5, 1.0, 0.0)];
    let poly = Polygon::new(&corners, crate::scene::MaterialId(0), Rgb::BLACK, String::new()).unwrap();
    assert!((sampled_area(&poly) - poly.area).abs() < 1e-6);
    let mut rng = Rng::new(3);
    let n = 100_000;
    let (mut left, mut low) = (0u32, 0u32);
    for _ in 0..n {
        let uv = Vec2::new(rng.next_f32(), rng.next_f32());
        let p = uniform_point(0, &poly, uv, rng.next_f32());
        left += u32::from(p.x < 1.0);
        low += u32::from(p.y < 0.5);
    }
    // Left half: 0.75 of 1.5; below y = 0.5: (2 + 1.5) / 2 * 0.5 = 0.875 of 1.5.
    // Binomial noise with n = 10^5 is about 0.0016; allow 4 sigma.
    let (fl, fy) = (f64::from(left) / n as f64, f64::from(low) / n as f64);
    assert!((fl - 0.5).abs() < 0.0065, "left fraction {fl}");
    assert!((fy - 0.875 / 1.5).abs() < 0.0065, "lower fraction {fy}");
}

#[test]
fn near_mirror_lobes_stay_finite() {
    let bsdf = Bsdf::new(&glossy(1.0, 0.0, 1e6)).unwrap();
    let got = sampled_albedo(&bsdf, 0.7, 20_000);
    assert!(got.is_finite() && (got - 1.0).abs() < 0.05, "albedo {got}");
}
