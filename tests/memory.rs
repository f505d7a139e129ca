//! Resource bounds: a solve whose refinement would grow without end stops at
//! the memory bound with an error naming it, and the process's peak resident memory stays
//! within a small multiple of that bound.
//!
//! This file holds a single test so that the process's high-water mark is this solve's own.

mod common;

use glam::Vec3;
use trirad::pipeline::{render_scene, RenderError, RenderSettings};
use trirad::scene::{Camera, Material, Scene};
use trirad::solver::{Quality, Silent, SolveError, SolverParams};
use trirad::Rgb;

/// A glossy floor under a square lamp: tight bounds and the smallest Aeps refine it without end.
fn lamp_over_glossy_floor() -> Scene {
    let floor = common::quad(
        [
            Vec3::new(-0.5, 0.0, 0.5),
            Vec3::new(0.5, 0.0, 0.5),
            Vec3::new(0.5, 0.0, -0.5),
            Vec3::new(-0.5, 0.0, -0.5),
        ],
        0,
        Rgb::BLACK,
    );
    let lamp = common::quad(
        [
            Vec3::new(-0.5, 1.0, -0.5),
            Vec3::new(0.5, 1.0, -0.5),
            Vec3::new(0.5, 1.0, 0.5),
            Vec3::new(-0.5, 1.0, 0.5),
        ],
        1,
        Rgb::splat(1.0),
    );
    let mut glossy = Material::lambertian("floor", Rgb::splat(0.5));
    glossy.specular = Rgb::splat(0.3);
    glossy.exponent = 50.0;
    Scene::new(
        vec![floor, lamp],
        vec![glossy, Material::lambertian("lamp", Rgb::BLACK)],
        Camera::look_at(Vec3::new(0.0, 0.5, 2.0), Vec3::new(0.0, 0.3, 0.0), Vec3::Y, 1.0),
    )
}

#[test]
fn a_solve_past_the_memory_bound_stops_with_an_error_and_the_process_stays_bounded() {
    const BOUND_MB: usize = 200;
    let scene = lamp_over_glossy_floor();
    assert_eq!(scene.polygons.len(), 2, "both squares are valid polygons");
    let before = common::peak_rss_mb().unwrap_or(0.0);
    let settings = RenderSettings {
        width: 32,
        height: 32,
        params: SolverParams {
            feps: 1e-7,
            seps: 1e-7,
            ceps: 1e-7,
            aeps: 1e-12,
            // Counts far beyond what fits: only the memory bound can stop this solve.
            max_elements: usize::MAX / 4,
            max_triples: usize::MAX / 4,
            max_memory_mb: BOUND_MB,
            ..Quality::Draft.params()
        },
        ..RenderSettings::default()
    };
    let t0 = std::time::Instant::now();
    let result = render_scene(&scene, &settings, &Silent);
    let seconds = t0.elapsed().as_secs_f64();
    let peak = common::peak_rss_mb();
    eprintln!("peak RSS before {before:.1} MB, after {peak:?} MB, {seconds:.2} s");
    match result {
        Err(RenderError::Solve(err @ SolveError::Limit { what, limit })) => {
            let msg = err.to_string();
            eprintln!("stopped: {msg}");
            assert_eq!(limit, BOUND_MB);
            assert!(what.contains("memory"), "the memory bound stopped it, not {what}");
            assert!(msg.contains("200 MB"), "the message names the bound: {msg}");
        }
        Ok(out) => panic!("expected the memory bound, got {} triples", out.stats.triples),
        Err(other) => panic!("expected the memory bound, got {other}"),
    }
    let peak = peak.expect("Linux /proc/self/status has VmHWM");
    // The bound counts each link twice at the larger link size; vector growth can add up to
    // as much again. Measured: see the eprintln above (README "Extremes").
    assert!(peak < before + 2.0 * BOUND_MB as f64, "peak RSS {peak:.0} MB for a {BOUND_MB} MB bound");
    assert!(seconds < 60.0, "the bound stops refinement promptly: {seconds:.1} s");
}
