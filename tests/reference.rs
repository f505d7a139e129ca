//! The path-traced reference against answers known in closed form, its convergence rate, and
//! its independence of the thread count.

use std::cell::Cell;

use glam::Vec3;
use trirad::brdf::max_glossy_albedo;
use trirad::geometry::Tracer;
use trirad::reference::{render_reference, render_reference_with_variance, ReferenceParams};
use trirad::render::image::Image;
use trirad::scene::{Camera, Material, MaterialId, Polygon, Scene};
use trirad::Rgb;

fn never() -> bool {
    false
}

/// A quad whose front face looks towards `inside`.
fn quad_facing(corners: [Vec3; 4], inside: Vec3, material: u32, emission: Rgb) -> Polygon {
    let make =
        |c: &[Vec3]| Polygon::new(c, MaterialId(material), emission, String::new()).expect("test quad");
    let p = make(&corners);
    if p.normal.dot(inside - p.centroid()) > 0.0 {
        p
    } else {
        let mut reversed = corners;
        reversed.reverse();
        make(&reversed)
    }
}

/// The cube [-1, 1]^3 as six inward-facing quads of one material, all emitting `emission`.
fn closed_box(material: Material, emission: Rgb) -> Scene {
    let mut polygons = Vec::new();
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            let corner = |a: f32, b: f32| {
                let mut v = [0.0; 3];
                v[axis] = side;
                v[(axis + 1) % 3] = a;
                v[(axis + 2) % 3] = b;
                Vec3::from_array(v)
            };
            let corners = [corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)];
            polygons.push(quad_facing(corners, Vec3::ZERO, 0, emission));
        }
    }
    Scene::new(
        polygons,
        vec![material],
        Camera::look_at(Vec3::new(0.1, -0.2, 0.3), Vec3::new(1.0, 0.4, -0.7), Vec3::Y, 1.6),
    )
}

/// A square emitter above a Lambertian floor with an upright glossy plate of exponent `alpha`
/// behind; the camera sees floor and plate but not the emitter.
fn open_scene(alpha: f32, theta_bound: f32) -> Scene {
    let up = Vec3::new(0.0, 10.0, 0.0);
    let floor = quad_facing(
        [
            Vec3::new(-1.5, 0.0, -1.5),
            Vec3::new(1.5, 0.0, -1.5),
            Vec3::new(1.5, 0.0, 1.5),
            Vec3::new(-1.5, 0.0, 1.5),
        ],
        up,
        0,
        Rgb::BLACK,
    );
    let lamp = quad_facing(
        [
            Vec3::new(-0.5, 1.6, -0.5),
            Vec3::new(0.5, 1.6, -0.5),
            Vec3::new(0.5, 1.6, 0.5),
            Vec3::new(-0.5, 1.6, 0.5),
        ],
        Vec3::ZERO,
        0,
        Rgb::new(6.0, 5.5, 5.0),
    );
    let plate = quad_facing(
        [
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 1.2, -1.2),
            Vec3::new(-1.0, 1.2, -1.2),
        ],
        Vec3::new(0.0, 0.5, 5.0),
        1,
        Rgb::BLACK,
    );
    let gloss = Material {
        name: "plate".into(),
        diffuse: Rgb::new(0.1, 0.1, 0.15),
        specular: Rgb::splat(0.5),
        exponent: alpha,
        theta_bound,
        base_texture: None,
        emissive_texture: None,
    };
    Scene::new(
        vec![floor, lamp, plate],
        vec![Material::lambertian("floor", Rgb::new(0.6, 0.5, 0.4)), gloss],
        Camera::look_at(Vec3::new(0.0, 0.9, 2.6), Vec3::new(0.0, 0.0, -0.5), Vec3::Y, 55f32.to_radians()),
    )
}

fn params(width: u32, height: u32, spp: u32, seed: u64) -> ReferenceParams {
    ReferenceParams { width, height, spp, seed, ..ReferenceParams::default() }
}

fn channels(p: Rgb) -> [f32; 3] {
    p.to_array()
}

/// Root-mean-square error over pixels and channels of `image` against `reference`, with the
/// reference's own noise (its variance of the mean, `var_ref`) taken out of the squared error.
fn rmse_without_reference_noise(image: &Image, reference: &Image, var_ref: &Image) -> f64 {
    let mut se = 0.0f64;
    let mut var = 0.0f64;
    let mut count = 0usize;
    for ((a, b), v) in image.pixels.iter().zip(&reference.pixels).zip(&var_ref.pixels) {
        for c in 0..3 {
            let d = f64::from(channels(*a)[c] - channels(*b)[c]);
            se += d * d;
            var += f64::from(channels(*v)[c]);
            count += 1;
        }
    }
    ((se - var).max(0.0) / count as f64).sqrt()
}

#[test]
fn closed_box_radiance_is_emission_over_one_minus_reflectance() {
    let scene = closed_box(Material::lambertian("wall", Rgb::splat(0.5)), Rgb::splat(1.0));
    let tracer = Tracer::new(&scene);
    let p = ReferenceParams { max_depth: 1000, ..params(32, 32, 256, 7) };
    let (image, variance) = render_reference_with_variance(&scene, &tracer, &p, &never).unwrap();
    let exact = 2.0f64;
    let mean = image.pixels.iter().map(|p| f64::from(p.mean())).sum::<f64>() / 1024.0;
    // 2.6 * 10^5 samples: the mean's own noise is far below the 1% allowed.
    assert!((mean - exact).abs() < 0.01 * exact, "mean radiance {mean}, exact {exact}");
    let mut worst_sigma = 0.0f64;
    for (p, v) in image.pixels.iter().zip(&variance.pixels) {
        for c in 0..3 {
            let sigma = f64::from(channels(*v)[c]).sqrt();
            assert!(sigma > 0.0 && sigma < 0.1, "pixel noise {sigma}");
            let z = (f64::from(channels(*p)[c]) - exact).abs() / sigma;
            worst_sigma = worst_sigma.max(z);
        }
    }
    // 3072 pixel channels: beyond 5 sigma has odds ~2e-3 for all of them together under a
    // normal law; the estimate is deterministic, so this cannot flicker.
    assert!(worst_sigma < 5.0, "worst pixel {worst_sigma} sigma from {exact}");
    eprintln!("closed box: mean {mean:.5}, worst pixel {worst_sigma:.2} sigma");
}

/// Form factor from a differential area facing up at the origin to the rectangle
/// `[x0, x1] x [z0, z1]` parallel to it at height `h`: the corner formula summed by
/// inclusion and exclusion.
fn form_factor_to_rectangle(x0: f64, x1: f64, z0: f64, z1: f64, h: f64) -> f64 {
    let corner = |x: f64, z: f64| {
        let (a, b) = ((x / h).abs(), (z / h).abs());
        let (ra, rb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        let f = (a / ra * (b / ra).atan() + b / rb * (a / rb).atan()) / (2.0 * std::f64::consts::PI);
        f * x.signum() * z.signum()
    };
    corner(x1, z1) - corner(x0, z1) - corner(x1, z0) + corner(x0, z0)
}

#[test]
fn floor_under_two_emitters_matches_the_form_factor_formula() {
    // A Lambertian floor under a rectangular lamp made of two halves of different radiance
    // (which exercises picking emitters by power); the lamp's own material is black, so the
    // floor's radiance is exactly ρ Σ Le_k F_k: direct light only.
    let (rho, h) = (0.5f64, 1.0f32);
    let halves = [(-0.5f32, 0.0f32, 2.0f32), (0.0, 0.5, 8.0)];
    let mut polygons = vec![quad_facing(
        [
            Vec3::new(-4.0, 0.0, -4.0),
            Vec3::new(4.0, 0.0, -4.0),
            Vec3::new(4.0, 0.0, 4.0),
            Vec3::new(-4.0, 0.0, 4.0),
        ],
        Vec3::Y,
        0,
        Rgb::BLACK,
    )];
    for &(x0, x1, le) in &halves {
        let corners =
            [Vec3::new(x0, h, -0.5), Vec3::new(x1, h, -0.5), Vec3::new(x1, h, 0.5), Vec3::new(x0, h, 0.5)];
        polygons.push(quad_facing(corners, Vec3::ZERO, 1, Rgb::splat(le)));
    }
    let camera = Camera::look_at(Vec3::new(0.1, 0.9, 0.0), Vec3::new(0.1, 0.0, 0.0), Vec3::Z, 1.4);
    let scene = Scene::new(
        polygons,
        vec![Material::lambertian("floor", Rgb::splat(rho as f32)), Material::lambertian("lamp", Rgb::BLACK)],
        camera.clone(),
    );
    let tracer = Tracer::new(&scene);
    let (w, hgt) = (32u32, 32u32);
    let (image, variance) =
        render_reference_with_variance(&scene, &tracer, &params(w, hgt, 64, 21), &never).unwrap();
    let exact_at = |sx: f32, sy: f32| {
        let d = camera.ray_direction(sx, sy, 1.0);
        let p = camera.position + d * (-camera.position.y / d.y);
        let (px, pz) = (f64::from(p.x), f64::from(p.z));
        halves
            .iter()
            .map(|&(x0, x1, le)| {
                let f = form_factor_to_rectangle(
                    f64::from(x0) - px,
                    f64::from(x1) - px,
                    -0.5 - pz,
                    0.5 - pz,
                    f64::from(h),
                );
                rho * f64::from(le) * f
            })
            .sum::<f64>()
    };
    let (mut worst, mut dev_sum, mut var_sum, mut exact_sum) = (0.0f64, 0.0, 0.0, 0.0);
    for y in 0..hgt {
        for x in 0..w {
            // The pixel's box filter by an 8x8 midpoint rule: the radiance is smooth, so its
            // error is far below the noise.
            let q = 8;
            let exact = (0..q * q)
                .map(|k| {
                    let sx = (x as f32 + ((k % q) as f32 + 0.5) / q as f32) / w as f32;
                    let sy = (y as f32 + ((k / q) as f32 + 0.5) / q as f32) / hgt as f32;
                    exact_at(sx, sy)
                })
                .sum::<f64>()
                / f64::from(q * q);
            let (l, v) = (f64::from(image.get(x, y).g), f64::from(variance.get(x, y).g));
            worst = worst.max((l - exact).abs() / v.sqrt());
            dev_sum += l - exact;
            var_sum += v;
            exact_sum += exact;
        }
    }
    let n = f64::from(w * hgt);
    let mean_sigma = var_sum.sqrt() / n;
    eprintln!(
        "floor: mean {:.5} vs exact {:.5} ({:.2} sigma), worst pixel {worst:.2} sigma",
        exact_sum / n + dev_sum / n,
        exact_sum / n,
        (dev_sum / n) / mean_sigma
    );
    // 1024 pixels: 5 sigma for any of them, and for the mean, under a normal law.
    assert!(worst < 5.0, "worst pixel {worst} sigma off");
    assert!((dev_sum / n).abs() < 5.0 * mean_sigma, "mean off by {} sigma", (dev_sum / n) / mean_sigma);
}

#[test]
fn error_falls_as_one_over_root_samples() {
    let scene = open_scene(25.0, 85f32.to_radians());
    let tracer = Tracer::new(&scene);
    let (reference, var_ref) =
        render_reference_with_variance(&scene, &tracer, &params(16, 16, 4096, 101), &never).unwrap();
    assert!(reference.mean_luminance() > 0.02, "the scene is lit");
    // Light reflected by the glossy plate onto the floor makes the per-sample radiance
    // heavy-tailed, so one 16-spp image's RMSE is itself noisy: pool the squared errors of four
    // independent images per sample count.
    let rmse = |spp: u32, seed: u64| {
        let mse: f64 = (0..4)
            .map(|r| {
                let p = params(16, 16, spp, seed + r);
                let image = render_reference(&scene, &tracer, &p, &never).unwrap();
                rmse_without_reference_noise(&image, &reference, &var_ref).powi(2)
            })
            .sum();
        (mse / 4.0).sqrt()
    };
    let (e16, e256) = (rmse(16, 200), rmse(256, 300));
    let ratio = e256 / e16;
    eprintln!("rmse(16) {e16:.5}, rmse(256) {e256:.5}, ratio {ratio:.4} (ideal 0.25)");
    // 1/sqrt(16) = 0.25 for an unbiased estimator. Over twenty seeds this pooled ratio ranged
    // over [0.20, 0.31]; the band leaves room for that noise and for the jittered pixel grid,
    // which converges faster than 1/sqrt(spp) on edges.
    assert!((0.15..=0.4).contains(&ratio), "rmse ratio {ratio}");
}

#[test]
fn variance_predicts_the_spread_between_independent_renders() {
    // The reported variance is what tests subtract from squared errors: it must be neither
    // overstated on edges by the stratified pixel grid nor understated.
    let scene = open_scene(25.0, 85f32.to_radians());
    let tracer = Tracer::new(&scene);
    let render = |seed: u64| {
        render_reference_with_variance(&scene, &tracer, &params(32, 32, 32, seed), &never).unwrap()
    };
    let (mut spread, mut predicted) = (0.0f64, 0.0f64);
    for pair in 0..8 {
        let ((a, va), (b, vb)) = (render(10 + 2 * pair), render(11 + 2 * pair));
        for i in 0..a.pixels.len() {
            for c in 0..3 {
                let d = f64::from(channels(a.pixels[i])[c] - channels(b.pixels[i])[c]);
                spread += d * d;
                predicted += f64::from(channels(va.pixels[i])[c] + channels(vb.pixels[i])[c]);
            }
        }
    }
    let ratio = spread / predicted;
    eprintln!("squared difference / predicted variance: {ratio:.4}");
    // E[(a-b)^2] = var a + var b. The heavy tail of glossy-to-floor light leaves this pooled
    // ratio (8 pairs of 3072 pixel channels) a noise of several percent: over twenty seeds it
    // ranged over [0.89, 1.10].
    assert!((0.8..=1.25).contains(&ratio), "ratio {ratio}");
}

#[test]
fn glossy_closed_box_stays_within_its_albedo_bounds() {
    let (rho_d, rho_s, alpha) = (0.3f32, 0.3f32, 25.0f32);
    let bound = 85f32.to_radians();
    let wall = Material {
        name: "glossy wall".into(),
        diffuse: Rgb::splat(rho_d),
        specular: Rgb::splat(rho_s),
        exponent: alpha,
        theta_bound: bound,
        base_texture: None,
        emissive_texture: None,
    };
    let emission = 1.0f64;
    let scene = closed_box(wall, Rgb::splat(emission as f32));
    let tracer = Tracer::new(&scene);
    let p = ReferenceParams { max_depth: 1000, ..params(16, 16, 256, 9) };
    let (image, variance) = render_reference_with_variance(&scene, &tracer, &p, &never).unwrap();
    // With incident radiance between Lmin and Lmax everywhere, outgoing radiance is
    // E + a(θ) L with a the directional albedo, so L lies in [E/(1-a_min), E/(1-a_max)].
    // a_max = ρd + ρs max albedo(fg) (about 0.68 here); a_min = ρd, since sh cuts the lobe off
    // past 85°. The quadrature behind max_glossy_albedo is good to about 1%: allowed on top.
    let a_max = f64::from(rho_d + rho_s * max_glossy_albedo(alpha, bound));
    assert!(a_max < 1.0);
    let upper = emission / (1.0 - a_max) * 1.01;
    let lower = emission / (1.0 - f64::from(rho_d));
    let mut sum = 0.0;
    for (px, v) in image.pixels.iter().zip(&variance.pixels) {
        assert!(px.is_finite() && v.is_finite(), "pixel {px:?}, variance {v:?}");
        for c in 0..3 {
            let (l, sigma) = (f64::from(channels(*px)[c]), f64::from(channels(*v)[c]).sqrt());
            // Each pixel may stray 5 of its own standard deviations past a bound.
            assert!(l <= upper + 5.0 * sigma, "radiance {l} above {upper} (sigma {sigma})");
            assert!(l >= lower - 5.0 * sigma, "radiance {l} below {lower} (sigma {sigma})");
            sum += l;
        }
    }
    let mean = sum / (3.0 * image.pixels.len() as f64);
    assert!(mean > lower && mean < upper, "mean {mean} outside [{lower}, {upper}]");
    eprintln!("glossy box: mean {mean:.4} in [{lower:.4}, {upper:.4}]");
}

#[test]
fn image_does_not_depend_on_the_thread_count() {
    let scene = open_scene(25.0, 85f32.to_radians());
    let tracer = Tracer::new(&scene);
    for spp in [9, 10] {
        let p = params(24, 16, spp, 5);
        let render = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| render_reference_with_variance(&scene, &tracer, &p, &never)).unwrap()
        };
        assert_eq!(render(1), render(2), "spp {spp}");
    }
}

#[test]
fn cancelled_render_returns_nothing() {
    let scene = open_scene(25.0, 85f32.to_radians());
    let tracer = Tracer::new(&scene);
    let polls = Cell::new(0);
    let cancel = || {
        polls.set(polls.get() + 1);
        polls.get() > 1
    };
    assert!(render_reference(&scene, &tracer, &params(16, 64, 4, 1), &cancel).is_none());
    assert_eq!(polls.get(), 2, "stopped at the first poll that asked");
}

#[test]
fn extreme_exponents_and_horizon_bounds_stay_finite() {
    for (alpha, bound) in [(1.0f32, 85f32), (1e6, 85.0), (1.0, 90.0), (1e6, 90.0), (0.0, 90.0)] {
        let scene = open_scene(alpha, bound.to_radians());
        let tracer = Tracer::new(&scene);
        let (image, variance) =
            render_reference_with_variance(&scene, &tracer, &params(16, 16, 16, 3), &never).unwrap();
        let finite = |im: &Image| im.pixels.iter().all(|p| p.is_finite() && p.r >= 0.0);
        assert!(finite(&image) && finite(&variance), "α {alpha}, bound {bound}°");
        assert!(image.mean_luminance() > 0.0, "α {alpha}, bound {bound}°: lit");
    }
}
