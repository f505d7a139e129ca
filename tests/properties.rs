//! Property tests over random small scenes and random solver parameters:
//! no NaN or infinity in any radiance, reflected energy never above incident (a closed box never
//! passes `E_max / (1 - a_max)`, and `Σ_k R_ijk ≤ 1` for the glossy lobe), and the image is
//! invariant under uniform scaling and rigid motion of scene and camera.
//!
//! The runs are deterministic: a fixed proptest seed and no failure persistence, so CI sees the
//! same cases every time. `TRIRAD_PROPTEST_SEED` and `TRIRAD_PROPTEST_CASES` explore others.

mod common;

use std::f32::consts::PI;

use glam::{Quat, Vec3};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use trirad::brdf::{glossy_lobe, max_glossy_albedo};
use trirad::geometry::Tracer;
use trirad::pipeline::{render_scene, solve_scene, RenderOutput, RenderSettings};
use trirad::render::relative_rmse;
use trirad::scene::{Camera, Material, MaterialId, Polygon, Scene};
use trirad::solver::{Quality, Silent, SolverParams};
use trirad::Rgb;

fn config(cases: u32) -> Config {
    let seed = std::env::var("TRIRAD_PROPTEST_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let cases = std::env::var("TRIRAD_PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(cases);
    Config { cases, rng_seed: RngSeed::Fixed(seed), failure_persistence: None, ..Config::default() }
}

/// A material: Lambertian, or glossy with an exponent from 1 to 10^6, scaled so that its
/// largest directional albedo `ρd + ρs · max albedo` is `total` (the importer's energy rule).
#[derive(Clone, Debug)]
struct MatSpec {
    diffuse: [f32; 3],
    glossy_share: f32,
    log_exponent: f32,
    total: f32,
}

fn mat_spec(max_total: f32, max_log_exponent: f32) -> impl Strategy<Value = MatSpec> {
    (
        prop::array::uniform3(0.0f32..1.0),
        prop_oneof![Just(0.0f32), 0.1f32..1.0],
        0.0..max_log_exponent,
        0.0..max_total,
    )
        .prop_map(|(diffuse, glossy_share, log_exponent, total)| MatSpec {
            diffuse,
            glossy_share,
            log_exponent,
            total,
        })
}

impl MatSpec {
    fn material(&self) -> Material {
        let dmax = self.diffuse.iter().copied().fold(1e-3, f32::max);
        let d = self.diffuse.map(|c| c / dmax * self.total * (1.0 - self.glossy_share));
        let mut m = Material::lambertian("m", Rgb::new(d[0], d[1], d[2]));
        if self.glossy_share > 0.0 {
            m.exponent = 10f32.powf(self.log_exponent);
            let a = max_glossy_albedo(m.exponent, m.theta_bound);
            m.specular = Rgb::splat(self.total * self.glossy_share / a.max(1e-6));
        }
        m
    }

    /// The largest directional albedo this material can have, by the same rule.
    fn albedo_bound(&self, m: &Material) -> f32 {
        m.diffuse.max_channel() + m.specular.max_channel() * max_glossy_albedo(m.exponent, m.theta_bound)
    }
}

/// A free quad inside the unit box: centre and two half-edge vectors.
#[derive(Clone, Debug)]
struct QuadSpec {
    center: [f32; 3],
    a: [f32; 3],
    b: [f32; 3],
    size: (f32, f32),
    emission: f32,
    mat: MatSpec,
}

fn quad_spec(max_log_exponent: f32) -> impl Strategy<Value = QuadSpec> {
    (
        prop::array::uniform3(-0.6f32..0.6),
        prop::array::uniform3(-1.0f32..1.0),
        prop::array::uniform3(-1.0f32..1.0),
        (0.1f32..0.4, 0.1f32..0.4),
        prop_oneof![3 => Just(0.0f32), 1 => 0.0f32..5.0],
        mat_spec(0.9, max_log_exponent),
    )
        .prop_map(|(center, a, b, size, emission, mat)| QuadSpec { center, a, b, size, emission, mat })
}

/// A small open-ended scene: a box of walls, a ceiling lamp and one to three free quads.
#[derive(Clone, Debug)]
struct SceneSpec {
    walls: MatSpec,
    lamp_at: (f32, f32),
    lamp_half: f32,
    lamp_emission: [f32; 3],
    quads: Vec<QuadSpec>,
    eye: [f32; 3],
    target: [f32; 2],
}

/// Glossy exponents up to `10^max_log_exponent`.
fn scene_spec(max_log_exponent: f32) -> impl Strategy<Value = SceneSpec> {
    (
        mat_spec(0.9, max_log_exponent),
        (-0.5f32..0.5, -0.5f32..0.5),
        0.1f32..0.4,
        prop::array::uniform3(0.1f32..20.0),
        prop::collection::vec(quad_spec(max_log_exponent), 1..=3),
        prop::array::uniform3(-0.3f32..0.3),
        prop::array::uniform2(-0.3f32..0.3),
    )
        .prop_map(|(walls, lamp_at, lamp_half, lamp_emission, quads, eye, target)| SceneSpec {
            walls,
            lamp_at,
            lamp_half,
            lamp_emission,
            quads,
            eye,
            target,
        })
}

fn v(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

impl SceneSpec {
    fn scene(&self) -> Scene {
        let mut materials = vec![self.walls.material(), Material::lambertian("lamp", Rgb::BLACK)];
        let mut polygons = common::box_faces(Vec3::splat(-1.0), Vec3::splat(1.0), 0, Rgb::BLACK);
        let (x, z, h) = (self.lamp_at.0, self.lamp_at.1, self.lamp_half);
        let e = self.lamp_emission;
        polygons.push(common::quad(
            [
                Vec3::new(x - h, 0.99, z - h),
                Vec3::new(x + h, 0.99, z - h),
                Vec3::new(x + h, 0.99, z + h),
                Vec3::new(x - h, 0.99, z + h),
            ],
            1,
            Rgb::new(e[0], e[1], e[2]),
        ));
        for q in &self.quads {
            let a = v(q.a).normalize_or(Vec3::X) * q.size.0;
            let b = a.cross(v(q.b)).normalize_or(Vec3::Y) * q.size.1;
            let c = v(q.center);
            materials.push(q.mat.material());
            let id = MaterialId(materials.len() as u32 - 1);
            if let Some(p) = Polygon::new(
                &[c - a - b, c + a - b, c + a + b, c - a + b],
                id,
                Rgb::splat(q.emission),
                String::new(),
            ) {
                polygons.push(p);
            }
        }
        let t = self.target;
        let camera =
            Camera::look_at(v(self.eye) + Vec3::Z * 0.95, Vec3::new(t[0], t[1] - 0.2, -1.0), Vec3::Y, 1.1);
        Scene::new(polygons, materials, camera)
    }
}

/// Solver knobs across and past the presets' range (coarse enough to keep each case quick).
fn params() -> impl Strategy<Value = SolverParams> {
    (-1.6f32..-0.5, -1.6f32..-0.5, -2.5f32..-1.5, any::<u64>(), 1u32..=2).prop_map(|(f, s, a, seed, spp)| {
        SolverParams {
            feps: 10f32.powf(f),
            seps: 10f32.powf(s),
            ceps: 10f32.powf(s),
            aeps: 10f32.powf(a),
            seed,
            spp_side: spp,
            ..Quality::Draft.params()
        }
    })
}

fn settings(params: SolverParams) -> RenderSettings {
    RenderSettings { width: 24, height: 24, params, ..RenderSettings::default() }
}

fn render(scene: &Scene, settings: &RenderSettings) -> Result<RenderOutput, TestCaseError> {
    render_scene(scene, settings, &Silent).map_err(|e| TestCaseError::fail(format!("render failed: {e}")))
}

proptest! {
    #![proptest_config(config(24))]

    /// Every radiance the solver stores (element, patch and glossy interaction) and every pixel
    /// is finite and non-negative.
    #[test]
    fn radiance_is_finite_and_non_negative(spec in scene_spec(6.0), params in params()) {
        let scene = spec.scene();
        let tracer = Tracer::new(&scene);
        let solved = solve_scene(&scene, &tracer, &params, &Silent)
            .map_err(|e| TestCaseError::fail(format!("solve failed: {e}")))?;
        let h = &solved.hierarchy;
        for (n, p) in h.patches.iter().enumerate() {
            prop_assert!(p.b.is_finite() && p.b.min_channel() >= 0.0, "patch {n} radiance {:?}", p.b);
        }
        for (n, node) in h.nodes.iter().enumerate() {
            prop_assert!(node.l.is_finite() && node.l.min_channel() >= 0.0, "interaction {n} radiance {:?}", node.l);
        }
        prop_assert!(solved.report.residual.is_finite());
        let out = render(&scene, &settings(params))?;
        for p in &out.image.pixels {
            prop_assert!(p.is_finite() && p.min_channel() >= 0.0, "pixel {p:?}");
        }
    }
}

/// A closed box of random proportions whose faces have random materials (directional albedo at
/// most `a` each) and random emission: the exact radiance is at most `E_max / (1 - a_max)`
/// everywhere, since each bounce returns at most the fraction `a_max` of what arrives.
#[derive(Clone, Debug)]
struct BoxSpec {
    half: [f32; 3],
    faces: Vec<(MatSpec, f32)>,
}

fn box_spec() -> impl Strategy<Value = BoxSpec> {
    (prop::array::uniform3(0.3f32..2.0), prop::collection::vec((mat_spec(0.95, 6.0), 0.0f32..4.0), 6))
        .prop_map(|(half, faces)| BoxSpec { half, faces })
}

proptest! {
    #![proptest_config(config(10))]

    #[test]
    fn a_closed_box_never_reflects_more_than_it_receives(spec in box_spec(), params in params()) {
        let h = v(spec.half);
        let mut polygons = common::box_faces(-h, h, 0, Rgb::BLACK);
        let mut materials = Vec::new();
        let (mut e_max, mut a_max) = (0.0f32, 0.0f32);
        for (n, (poly, (mat, e))) in polygons.iter_mut().zip(&spec.faces).enumerate() {
            let m = mat.material();
            a_max = a_max.max(mat.albedo_bound(&m));
            e_max = e_max.max(*e);
            poly.material = MaterialId(n as u32);
            poly.emission = Rgb::splat(*e);
            materials.push(m);
        }
        prop_assume!(e_max > 0.0);
        let camera = Camera::look_at(h * Vec3::new(0.3, 0.2, 0.8), -h * Vec3::new(0.2, 0.3, 1.0), Vec3::Y, 1.2);
        let scene = Scene::new(polygons, materials, camera);
        let bound = e_max / (1.0 - a_max);
        let out = render(&scene, &settings(params))?;
        let brightest = out.image.pixels.iter().map(|p| p.max_channel()).fold(0.0f32, f32::max);
        // 1% for the gather's stopping tolerance and the per-pixel re-evaluation of form factors.
        prop_assert!(brightest <= bound * 1.01, "brightest pixel {brightest} > E/(1-a) = {bound} (a = {a_max})");
    }

    /// `Σ_k R_ijk ≤ 1` (section 2.2, property 1) for the glossy lobe as the solver evaluates it:
    /// light arriving at a small reflector from any direction, sent on to a fine tiling of the
    /// hemisphere, never leaves with more than the reflectance the importer allows.
    #[test]
    fn glossy_area_reflectance_over_all_receivers_is_at_most_one(
        log_exponent in 0.0f32..3.0,
        theta in 0.0f32..(84.0f32.to_radians()),
        phi in 0.0f32..(2.0 * PI),
    ) {
        let exponent = 10f32.powf(log_exponent);
        let theta_bound = 85f32.to_radians();
        // The importer's rule: ρs · max albedo ≤ 1.
        let rho_s = 1.0 / max_glossy_albedo(exponent, theta_bound);
        let n = Vec3::Z;
        let wi = Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
        // Receivers: a 512 x 128 tiling of the hemisphere in (φ, cos θ); each tile's solid angle
        // times cos θ is its form factor from a point reflector divided by π.
        let (n_phi, n_mu) = (512, 128);
        let mut sum = 0.0f64;
        for a in 0..n_phi {
            for b in 0..n_mu {
                // Midpoint in φ, and in μ² so the tiles are denser near the normal where
                // the lobe of a large exponent sits.
                let p = (a as f32 + 0.5) / n_phi as f32 * 2.0 * PI;
                let (t0, t1) = (b as f32 / n_mu as f32, (b + 1) as f32 / n_mu as f32);
                let (mu0, mu1) = (t0.sqrt(), t1.sqrt());
                let mu = (0.5 * (t0 + t1)).sqrt();
                let s = (1.0 - mu * mu).max(0.0).sqrt();
                let wr = Vec3::new(s * p.cos(), s * p.sin(), mu);
                // ∫ cos θ dω over the tile = Δφ (μ1² - μ0²) / 2; F = that / π.
                let f = (2.0 * PI / n_phi as f32) * (mu1 * mu1 - mu0 * mu0) / 2.0 / PI;
                sum += (PI * f * rho_s * glossy_lobe(n, wi, wr, exponent, theta_bound)) as f64;
            }
        }
        // Quadrature error of the tiling: 2% at α = 1000, less below.
        prop_assert!(sum <= 1.02, "Σ_k R = {sum} at α = {exponent}, θ = {theta}");
    }
}

/// A rigid motion: a rotation about a random axis and a translation.
fn motion() -> impl Strategy<Value = (Quat, Vec3, f32)> {
    (
        prop::array::uniform3(-1.0f32..1.0),
        0.0f32..(2.0 * PI),
        prop::array::uniform3(-5.0f32..5.0),
        -2.0f32..3.0,
    )
        .prop_map(|(axis, angle, t, log_scale)| {
            (Quat::from_axis_angle(v(axis).normalize_or(Vec3::Z), angle), v(t), 10f32.powf(log_scale))
        })
}

proptest! {
    #![proptest_config(config(8))]

    /// Radiance does not depend on the scene's scale or placement: scaling by 10^-2 to 10^3 and
    /// moving the scene and camera together leaves the image as it was, up to the coverage of
    /// single edge pixels (compared over 4x4 blocks) and the rounding of refinement decisions.
    ///
    /// Exponents here go to 10^3: a box of near-mirror walls refines to millions of triples
    /// (5.3 million at 393 elements for α = 2.4·10^5 walls, ten seconds a solve), too slow for
    /// two solves a case on CI; the near-mirror extremes are in tests/extremes.rs.
    #[test]
    fn the_image_is_invariant_under_uniform_scaling_and_rigid_motion(
        spec in scene_spec(3.0),
        (q, t, k) in motion(),
    ) {
        let scene = spec.scene();
        // Coarser than draft keeps two solves per case quick; the invariance is the same.
        let mut st = settings(SolverParams { feps: 0.2, seps: 0.2, ceps: 0.2, aeps: 1e-2, ..Quality::Draft.params() });
        st.width = 32;
        st.height = 32;
        let out = render(&scene, &st)?;
        let moved = common::transform(&scene, &|p| q * (p * k) + t * k, &|d| q * d);
        let out2 = render(&moved, &st)?;
        let a = out.image.block_means(4);
        let b = out2.image.block_means(4);
        let mean = a.pixels.iter().map(|p| p.mean()).sum::<f32>() / a.pixels.len() as f32;
        prop_assume!(mean > 1e-3);
        // Block means are clamped to 1 already: this is `trirad compare`'s block_rel_rmse.
        let err = relative_rmse(&b, &a);
        let mean2 = b.pixels.iter().map(|p| p.mean()).sum::<f32>() / b.pixels.len() as f32;
        eprintln!("scale {k:.3e}: block rel RMSE {err:.4}, mean ratio {:.4}", mean2 / mean);
        // At seed 7 the eight cases come within 0.0002 of each other.
        prop_assert!((mean2 / mean - 1.0).abs() < 0.005, "mean ratio {}", mean2 / mean);
        prop_assert!(err < 0.01, "block rel RMSE {err}");
    }
}

/// Equal patches (a box's six walls, the children of any patch) must choose the same split
/// wherever the scene stands. This room (proptest's shrunk case: black glossy walls, α ≈ 100,
/// a glossy emitting quad) refined 135 k triples in place and 168 k and 187 k translated or
/// rotated, when ties between equal areas followed the last bits of the coordinates.
#[test]
fn a_room_of_equal_walls_refines_the_same_triples_wherever_it_stands() {
    let walls = MatSpec { diffuse: [0.0; 3], glossy_share: 0.7695, log_exponent: 1.998, total: 0.5818 };
    let quad = QuadSpec {
        center: [0.355, -0.3297, 0.2161],
        a: [0.0; 3],
        b: [0.0, 0.5439, 0.1032],
        size: (0.1738, 0.2668),
        emission: 0.866,
        mat: MatSpec {
            diffuse: [0.36, 0.217, 0.883],
            glossy_share: 0.56,
            log_exponent: 2.224,
            total: 0.2641,
        },
    };
    let spec = SceneSpec {
        walls,
        lamp_at: (0.0, 0.2722),
        lamp_half: 0.1,
        lamp_emission: [0.1; 3],
        quads: vec![quad],
        eye: [-0.1165, -0.1012, 0.006],
        target: [-0.026, 0.0193],
    };
    let scene = spec.scene();
    let mut st =
        settings(SolverParams { feps: 0.2, seps: 0.2, ceps: 0.2, aeps: 1e-2, ..Quality::Draft.params() });
    st.width = 32;
    st.height = 32;
    let Ok(out) = render(&scene, &st) else { panic!("the room in place did not render") };
    let q = Quat::from_xyzw(-0.3578, -0.7135, -0.0673, -0.5987).normalize();
    let t = Vec3::new(4.64, -0.52, 3.747);
    for (name, moved) in [
        ("translated", common::transform(&scene, &|p| p + t, &|d| d)),
        ("rotated", common::transform(&scene, &|p| q * p, &|d| q * d)),
    ] {
        let Ok(out2) = render(&moved, &st) else { panic!("the room {name} did not render") };
        let (n, n2) = (out.stats.triples as f64, out2.stats.triples as f64);
        assert!((n2 / n - 1.0).abs() < 1e-3, "{name}: {n2} triples against {n} in place");
        let err = relative_rmse(&out2.image.block_means(4), &out.image.block_means(4));
        assert!(err < 0.005, "{name}: block rel RMSE {err}");
    }
}
