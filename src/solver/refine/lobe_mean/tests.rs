use super::*;
use crate::brdf::glossy_lobe;
use crate::rgb::Rgb;
use crate::scene::{MaterialId, Polygon};

fn patch(input: u32, corners: &[Vec3]) -> PatchGeom {
    let p = Polygon::new(corners, MaterialId(0), Rgb::splat(0.0), String::new()).expect("a quad");
    PatchGeom::root(input, &p)
}

/// `S_kji` for a point reflector at `y` by brute force: midpoint grids over `i` and `k`.
fn quadrature(y: Vec3, n: Vec3, i: &PatchGeom, k: &PatchGeom, alpha: f32, theta_bound: f32) -> f64 {
    let (si, sk) = (48, 160);
    let grid = |side: u32, a: u32| {
        Vec2::new(((a % side) as f32 + 0.5) / side as f32, ((a / side) as f32 + 0.5) / side as f32)
    };
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for a in 0..si * si {
        let d = i.point(grid(si, a)) - y;
        let wi = d.normalize();
        let g = f64::from((n.dot(wi) * -i.normal.dot(wi) / d.length_squared()).max(0.0));
        let mut lobe = 0.0f64;
        for b in 0..sk * sk {
            let e = k.point(grid(sk, b)) - y;
            let wo = e.normalize();
            let dw = f64::from((-k.normal.dot(wo)).max(0.0) / e.length_squared());
            lobe += f64::from(glossy_lobe(n, wi, wo, alpha, theta_bound) * n.dot(wo).max(0.0)) * dw;
        }
        num += g * lobe * f64::from(k.area) / f64::from(sk * sk);
        den += g;
    }
    let proj = PI * crate::geometry::form_factor::form_factor_point_polygon(y, n, k.vertices(), k.normal);
    num / den / f64::from(proj)
}

#[test]
fn points_on_the_reflector_steady_a_narrow_lobe_mean_whose_footprint_crosses_the_receiver() {
    // A lamp above a reflector j whose α = 500 reflection sweeps across the top edge of a
    // wall k as the point on j moves: where on j the light reflects decides how much of
    // the footprint lands on k. Over 200 seeds the estimate's relative spread is 0.112 with
    // 4x4 points of 2 samples, 0.158 with 2x2 of 16 (4x4 of 4: 0.077; 8x8 of 1: 0.084).
    let j = patch(
        0,
        &[
            Vec3::new(-0.5, 0., -0.5),
            Vec3::new(-0.5, 0., 0.5),
            Vec3::new(0.5, 0., 0.5),
            Vec3::new(0.5, 0., -0.5),
        ],
    );
    let lamp = patch(
        1,
        &[
            Vec3::new(-1.6, 2., -0.1),
            Vec3::new(-1.4, 2., -0.1),
            Vec3::new(-1.4, 2., 0.1),
            Vec3::new(-1.6, 2., 0.1),
        ],
    );
    let wall = patch(
        2,
        &[Vec3::new(2., 1., -1.), Vec3::new(2., 1., 1.), Vec3::new(2., 3., 1.), Vec3::new(2., 3., -1.)],
    );
    let info = InputInfo {
        root: j,
        rho_d: Rgb::splat(0.1),
        rho_s: Rgb::splat(0.6),
        alpha: 500.0,
        theta_bound: 85f32.to_radians(),
        emits: false,
        sampled_emission: 0.0,
    };
    let spread = |sampling: (u32, u32)| {
        let v: Vec<f64> = (0..200)
            .map(|s| {
                f64::from(mean_lobe_sampled(
                    &lamp,
                    &j,
                    &wall,
                    &info,
                    s,
                    (sampling.0, sampling.1, sampling.0),
                    |ys| lobe_projection(ys, j.normal, &wall),
                ))
            })
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
        (mean, var.sqrt() / mean)
    };
    let (old_mean, old) = spread((2, 16));
    let (new_mean, new) = spread((LOBE_POINT_SIDE, LOBE_SAMPLES));
    assert!(old_mean > 0.0 && (new_mean / old_mean - 1.0).abs() < 0.05, "{new_mean} against {old_mean}");
    assert!(new < 0.8 * old, "relative spread {new} with the points, {old} with 2x2 of 16");
}

#[test]
fn the_triple_lobe_estimate_is_the_mean_of_the_lobe_over_both_patches() {
    // A small floor patch j at the foot of a wall k, lit by a ceiling i above it (near: its
    // directions are drawn over its solid angle) and by a small far patch (drawn by area).
    // Pairing the strata of i and k one for one made the mean over corresponding corners
    // only: 0.671 where the two patches' mean is 0.714. From the ceiling the estimate stands
    // 1.4-2.1% above the quadrature (each point's mean is a ratio to its own kernel sum;
    // 2.1% at α = 300 over 4096 seeds too), from the far patch within 0.1%.
    let c = Vec3::new(0.25, 0.0, 0.25);
    let h = 0.01;
    let j = patch(
        0,
        &[
            c + Vec3::new(-h, 0., -h),
            c + Vec3::new(-h, 0., h),
            c + Vec3::new(h, 0., h),
            c + Vec3::new(h, 0., -h),
        ],
    );
    let k = patch(
        1,
        &[Vec3::new(0., 0., 0.), Vec3::new(0.5, 0., 0.), Vec3::new(0.5, 0.5, 0.), Vec3::new(0., 0.5, 0.)],
    );
    let ceiling = patch(
        2,
        &[Vec3::new(-1., 2., 0.5), Vec3::new(1.5, 2., 0.5), Vec3::new(1.5, 2., 3.), Vec3::new(-1., 2., 3.)],
    );
    let far = patch(
        3,
        &[Vec3::new(0., 1.5, 4.), Vec3::new(0.4, 1.5, 4.), Vec3::new(0.4, 1.5, 4.4), Vec3::new(0., 1.5, 4.4)],
    );
    for (name, i) in [("ceiling", ceiling), ("far patch", far)] {
        for alpha in [30.0f32, 300.0] {
            let info = InputInfo {
                root: j,
                rho_d: Rgb::splat(0.1),
                rho_s: Rgb::splat(0.6),
                alpha,
                theta_bound: 85f32.to_radians(),
                emits: false,
                sampled_emission: 0.0,
            };
            let exact = quadrature(c, j.normal, &i, &k, alpha, info.theta_bound);
            let mean = |share: f32, seeds: u64| {
                (0..seeds)
                    .map(|s| {
                        f64::from(mean_lobe(&i, &j, &k, &info, s, share, |ys| {
                            lobe_projection(ys, j.normal, &k)
                        }))
                    })
                    .sum::<f64>()
                    / seeds as f64
            };
            let full = mean(FULL_SHARE, 1024);
            assert!((full / exact - 1.0).abs() < 0.025, "{name}, α = {alpha}: {full} against {exact}");
            // A triple that carries little reads a quarter of the points or one: that costs
            // noise, not bias (over 16384 seeds all three within 0.5% of each other).
            let full = mean(FULL_SHARE, 16384);
            for share in [FULL_SHARE / 4.0, FULL_SHARE / 1000.0] {
                let part = mean(share, 16384);
                assert!(
                    (part / full - 1.0).abs() < 0.015,
                    "{name}, α = {alpha}, share {share}: {part} against {full} with all points"
                );
            }
        }
    }
}
