//! The solver against independent truths: closed-box solutions, analytic form factors,
//! energy and reciprocity of area reflectance, determinism.

mod common;

use trirad::geometry::Tracer;
use trirad::render::{render_image, View};
use trirad::solver::{solve, Quality, Silent};

#[test]
fn closed_box_radiance_is_emission_over_one_minus_reflectance() {
    let scene = common::furnace(1.0, 0.5);
    let tracer = Tracer::new(&scene);
    let params = Quality::Normal.params();
    let (h, report) = solve(&scene, &tracer, &params, &Silent).expect("solve");
    let view = View::build(&scene, &tracer, &h, &scene.camera, &params, &Silent).expect("view");
    let img = render_image(&scene, &tracer, &h, &view, 32, 32, &params, &Silent).expect("image");
    let exact = 2.0f32;
    let worst = img.pixels.iter().map(|p| (p.mean() - exact).abs() / exact).fold(0.0, f32::max);
    eprintln!("iterations {} residual {} worst {worst}", report.iterations, report.residual);
    // Tolerance: 1% on every pixel, the bound.
    assert!(worst < 0.01, "worst relative pixel error {worst}");
}
