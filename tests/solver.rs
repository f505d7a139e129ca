//! The solver against independent truths: closed-box solutions, analytic form factors,
//! energy and reciprocity of area reflectance, linear growth, determinism, and agreement with a
//! converged path-traced reference of the same scene and BRDF.

mod common;

use std::f32::consts::PI;

use glam::Vec3;
use trirad::brdf::glossy_lobe;
use trirad::geometry::form_factor::form_factor_disk;
use trirad::geometry::form_factor::patch_form_factor;
use trirad::geometry::{PatchGeom, Tracer};
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::reference::ReferenceParams;
use trirad::render::{render_image, Image, View};
use trirad::rgb::Rgb;
use trirad::scene::{load_slice, samples, Camera, Material, MaterialId, Polygon, Scene};
use trirad::solver::{solve, Quality, Silent};

fn sample(name: &str) -> Scene {
    load_slice(samples::get(name).expect("sample exists")).expect("sample loads")
}

fn square(corners: [Vec3; 4]) -> PatchGeom {
    let p = Polygon::new(&corners, MaterialId(0), Rgb::BLACK, String::new()).expect("square");
    PatchGeom::root(0, &p)
}

/// `F_ji` over `j` split into `4^depth` elements: the area-weighted mean of the elements' estimates.
fn refined_form_factor(j: &PatchGeom, i: &PatchGeom, depth: u32) -> f32 {
    if depth == 0 {
        return patch_form_factor(j, i).0;
    }
    j.children().iter().map(|c| c.area * refined_form_factor(c, i, depth - 1)).sum::<f32>() / j.area
}

/// Howell's catalogue C-11: directly opposed parallel a x b rectangles a distance c apart.
fn parallel_rectangles(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let t1 = ((1.0 + x * x) * (1.0 + y * y) / (1.0 + x * x + y * y)).sqrt().ln();
    let t2 = x * (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan();
    let t3 = y * (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan();
    let t4 = x * x.atan() + y * y.atan();
    2.0 / (std::f64::consts::PI * x * y) * (t1 + t2 + t3 - t4)
}

/// Howell's catalogue C-14 with equal sides: perpendicular unit squares sharing an edge.
const PERPENDICULAR_UNIT_SQUARES: f64 = 0.200_043_8;

#[test]
fn form_factors_match_the_analytic_values_for_unit_squares() {
    let v = Vec3::new;
    let floor = square([v(0., 0., 0.), v(0., 0., 1.), v(1., 0., 1.), v(1., 0., 0.)]);
    for d in [0.5f32, 1.0, 2.0] {
        let ceiling = square([v(0., d, 0.), v(1., d, 0.), v(1., d, 1.), v(0., d, 1.)]);
        let exact = parallel_rectangles(1.0, 1.0, d as f64) as f32;
        let f = refined_form_factor(&floor, &ceiling, 3);
        // 64 elements with 4 Gauss points each: well under 1%.
        assert!((f - exact).abs() < 0.01 * exact, "parallel at {d}: {f} vs {exact}");
        // The paper's disk estimate at the centres errs by O(Fd^2) (section 4.2).
        let fd = form_factor_disk(floor.center, floor.normal, ceiling.center, ceiling.normal, ceiling.area);
        assert!((fd - exact).abs() < 1.5 * fd * fd + 0.01, "disk estimate at {d}: {fd} vs {exact}");
    }
    let wall = square([v(0., 0., 0.), v(1., 0., 0.), v(1., 1., 0.), v(0., 1., 0.)]);
    let floor_z = square([v(0., 0., 0.), v(0., 0., 1.), v(1., 0., 1.), v(1., 0., 0.)]);
    let f = refined_form_factor(&floor_z, &wall, 4) as f64;
    // Touching along an edge, the integrand is singular there: 1% still holds at depth 4.
    assert!((f - PERPENDICULAR_UNIT_SQUARES).abs() < 0.01 * PERPENDICULAR_UNIT_SQUARES, "perpendicular: {f}");
    let fd = form_factor_disk(floor_z.center, floor_z.normal, wall.center, wall.normal, wall.area);
    assert!(fd.is_finite() && fd <= 1.0, "disk estimate stays bounded where patches touch: {fd}");
}

#[test]
fn closed_box_radiance_is_emission_over_one_minus_reflectance() {
    for (e, rho) in [(1.0f32, 0.5f32), (0.25, 0.8)] {
        let scene = common::furnace(e, rho);
        let tracer = Tracer::new(&scene);
        let params = Quality::Normal.params();
        let (h, report) = solve(&scene, &tracer, &params, &Silent).expect("solve");
        let view = View::build(&scene, &tracer, &h, &scene.camera, &params, &Silent).expect("view");
        let img = render_image(&scene, &tracer, &h, &view, (32, 32), &params, &Silent).expect("image");
        let exact = e / (1.0 - rho);
        let worst = img.pixels.iter().map(|p| (p.mean() - exact).abs() / exact).fold(0.0, f32::max);
        assert!(report.residual < params.tolerance, "converged: residual {}", report.residual);
        // The bound: 1% on every pixel.
        assert!(worst < 0.01, "E={e} ρ={rho}: worst relative pixel error {worst}");
    }
}

/// A closed glossy box split into `4^depth` elements a face.
fn glossy_box_elements(depth: u32) -> (Vec<PatchGeom>, Material) {
    let faces = common::box_faces(Vec3::splat(-1.0), Vec3::splat(1.0), 0, Rgb::BLACK);
    let mut elements: Vec<PatchGeom> =
        faces.iter().enumerate().map(|(i, f)| PatchGeom::root(i as u32, f)).collect();
    for _ in 0..depth {
        elements = elements.iter().flat_map(|e| e.children()).collect();
    }
    let mut m = Material::lambertian("glossy", Rgb::BLACK);
    m.specular = Rgb::splat(0.7);
    m.exponent = 25.0;
    (elements, m)
}

fn area_reflectance(i: &PatchGeom, j: &PatchGeom, k: &PatchGeom, m: &Material) -> f32 {
    // R_ijk = π F_jk S_ijk: light from k reflected at j toward i (section 2.3).
    let f = patch_form_factor(j, k).0;
    let wi = (k.center - j.center).normalize();
    let wr = (i.center - j.center).normalize();
    PI * f * m.specular.r * glossy_lobe(j.normal, wi, wr, m.exponent, m.theta_bound)
}

/// The BRDF's lobe read at patch centres, as section 2.3's `π F S` reads it. The solver's own
/// links (`link_triple`, with its energy cap and lobe means) are checked for the same properties
/// by `linked_area_reflectances_conserve_energy_and_the_centre_lobe_is_reciprocal`.
#[test]
fn the_lobe_at_patch_centres_conserves_energy_and_is_reciprocal() {
    let (el, m) = glossy_box_elements(3);
    let (fine, _) = glossy_box_elements(4);
    let albedo_bound = m.specular.r * trirad::brdf::max_glossy_albedo(m.exponent, m.theta_bound);
    let mut checked = 0;
    for (a, i) in el.iter().enumerate().step_by(7) {
        for (b, j) in el.iter().enumerate().step_by(5) {
            // The midpoint estimate `π F S` is for patches small against their distances
            // (section 2.3): reflectors away from the box's edges, sources off their face.
            // Near grazing the α = 25 lobe is narrower than the receivers and the midpoint rule
            // swings by tens of percent either way, so only incidences up to 70° are checked.
            let in_face = (j.center - j.normal * j.normal.dot(j.center)).abs().max_element();
            let theta_i = j.normal.dot((i.center - j.center).normalize()).acos();
            if i.key.input == j.key.input || a == b || in_face > 0.5 || theta_i > 70f32.to_radians() {
                continue;
            }
            let albedo = m.specular.r * trirad::brdf::glossy_albedo(theta_i, m.exponent, m.theta_bound);
            let sum: f32 = fine
                .iter()
                .filter(|k| k.key.input != j.key.input)
                .map(|k| area_reflectance(i, j, k, &m))
                .sum();
            // Σ_k R_ijk ≤ 1 (property 1), and it is the lobe's directional albedo: over 256
            // receivers a face the midpoint rule is within 5% of the integral.
            assert!(
                sum <= albedo_bound * 1.05 && sum <= 1.0,
                "Σ_k R = {sum} for ({a},{b}), bound {albedo_bound}"
            );
            assert!((sum - albedo).abs() <= 0.05 * albedo, "Σ_k R = {sum}, albedo {albedo}");
            for k in el.iter().step_by(11).filter(|k| k.key.input != j.key.input && k.key != i.key) {
                let lhs = i.area * patch_form_factor(i, j).0 * area_reflectance(i, j, k, &m);
                let rhs = k.area * patch_form_factor(k, j).0 * area_reflectance(k, j, i, &m);
                // A_i F_ij R_ijk = A_k F_kj R_kji (property 2), within the form-factor
                // estimates' error: 4-point quadrature of elements of a quarter of the face.
                let scale = lhs.abs().max(rhs.abs());
                if scale > 1e-6 {
                    assert!((lhs - rhs).abs() <= 0.15 * scale + 1e-7, "reciprocity {lhs} vs {rhs}");
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 100, "checked {checked} triples");
}

#[test]
fn triples_grow_linearly_with_elements() {
    for name in ["fig6-parallel", "fig6-perpendicular", "fig6-oriented"] {
        let scene = sample(name);
        let eps = if name.ends_with("oriented") { 0.005 } else { 0.1 };
        let pts = trirad::bench::growth(&scene, eps, 1e-2, 5).expect("growth");
        let slope = trirad::bench::log_log_slope(&pts, 3);
        assert!(slope < 1.2, "{name}: slope {slope} over {pts:?}");
        assert!(
            pts.windows(2).all(|w| w[1].triples >= w[0].triples),
            "{name}: triples never fall as n grows"
        );
    }
    let pts = trirad::bench::growth(&sample("fig6-perpendicular"), 0.1, 1e-2, 5).expect("growth");
    assert!(pts[4].triples > 4 * pts[0].triples, "refinement really follows n: {pts:?}");
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let scene = sample("cube-slabs");
    let settings = RenderSettings {
        width: 48,
        height: 48,
        params: Quality::Draft.params(),
        ..RenderSettings::default()
    };
    let run = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("pool");
        pool.install(|| render_scene(&scene, &settings, &Silent).expect("render"))
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.image, b.image);
    assert_eq!(
        (a.stats.elements, a.stats.triples, a.stats.iterations),
        (b.stats.elements, b.stats.triples, b.stats.iterations)
    );
    assert!(a.stats.links_by_kind.glossy > 0 && a.stats.links_by_kind.lambertian > 0);
}

fn agreement(name: &str, spp: u32) -> (f32, f32) {
    let scene = sample(name);
    let settings = RenderSettings::default();
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 256, height: 256, spp, seed: 99, max_depth: 64 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    let (rmse, ratio) = (a.rmse, a.ratio);
    eprintln!("{name}: rel RMSE {rmse:.4} (raw {:.4}), mean ratio {ratio:.4}", a.raw);
    (rmse, ratio)
}

#[test]
fn cornell_box_agrees_with_the_path_traced_reference() {
    let (rmse, ratio) = agreement("cornell", 256);
    // The bounds at normal quality, 256x256: 10% relative RMSE, 5% mean luminance.
    assert!(rmse < 0.10, "relative RMSE {rmse}");
    assert!((ratio - 1.0).abs() < 0.05, "mean ratio {ratio}");
}

#[test]
fn glossy_square_agrees_with_the_path_traced_reference() {
    for name in ["fig9-alpha25", "fig9-alpha100"] {
        let (rmse, ratio) = agreement(name, 256);
        // The bounds for glossy scenes: 20% relative RMSE, 10% mean luminance.
        assert!(rmse < 0.20, "{name}: relative RMSE {rmse}");
        assert!((ratio - 1.0).abs() < 0.10, "{name}: mean ratio {ratio}");
    }
}

#[test]
fn expansion_to_elements_stops_at_the_link_limit_before_allocating() {
    let scene = sample("cornell");
    let tracer = Tracer::new(&scene);
    let mut params = Quality::Draft.params();
    let (h, _) = solve(&scene, &tracer, &params, &Silent).expect("solve");
    let (links, expanded) = (h.dlinks.len() + h.tlinks.len(), h.leaf_links.len());
    assert!(expanded > 2 * links, "the expansion is larger than the refinement: {expanded} vs {links}");
    // A limit the refinement passes but the expansion would not: a clear error, no allocation.
    params.max_triples = (links + expanded) / 2;
    match solve(&scene, &tracer, &params, &Silent) {
        Err(e) => assert!(e.to_string().contains("element links"), "{e}"),
        Ok(_) => panic!("expected the element-link limit with {} allowed", params.max_triples),
    }
}

#[test]
fn a_kept_view_relit_equals_a_fresh_render_with_the_new_light() {
    use trirad::pipeline::{relight, solve_scene, view_scene_keeping};
    let scene = sample("cornell");
    let tracer = Tracer::new(&scene);
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let solved = solve_scene(&scene, &tracer, &settings.params, &Silent).expect("solve");
    let (first, kept) = view_scene_keeping(&scene, &tracer, &solved, &settings, &Silent).expect("view");
    // Re-weighing the kept view under the same solution is the image itself.
    assert!(trirad::render::relative_rmse(&kept.relit(&solved).image, &first.image) < 1e-5);
    let mut relit_scene = scene.clone();
    let lights = [("light".to_string(), Rgb::new(10.0, 20.0, 30.0))].into_iter().collect();
    assert!(relit_scene.override_lights(&lights).is_empty(), "the Cornell lamp is named light");
    let relit = relight(&relit_scene, &solved, &settings.params, &Silent).expect("relight");
    let fast = kept.relit(&relit);
    let fresh =
        render_scene(&relit_scene, &RenderSettings { lights, ..settings.clone() }, &Silent).expect("fresh");
    let d = trirad::render::relative_rmse(&fast.image, &fresh.image);
    // The same links and samples; only the choice of links re-evaluated per pixel (made by the
    // first solution's radiance) can differ: 1%.
    assert!(d < 0.01, "relit kept view vs fresh render: {d}");
    assert!(trirad::render::relative_rmse(&fast.image, &first.image) > 0.05, "the new light shows");
}

/// A scene of `polygons` seen by `camera`, without punctual lights.
fn room(polygons: Vec<Polygon>, materials: Vec<Material>, camera: Camera) -> Scene {
    Scene::new(polygons, materials, camera)
}

/// A quad centred on `c` spanning `c ± u ± v`, facing `n`.
fn rect(c: Vec3, u: Vec3, v: Vec3, n: Vec3, material: u32, emission: Rgb) -> Polygon {
    let mut k = [c - u - v, c + u - v, c + u + v, c - u + v];
    if (k[1] - k[0]).cross(k[2] - k[0]).dot(n) < 0.0 {
        k = [k[0], k[3], k[2], k[1]];
    }
    common::quad(k, material, emission)
}

/// A face of a box standing on the floor (it has no bottom).
#[derive(Clone, Copy, PartialEq, Debug)]
enum BoxFace {
    Top,
    PlusX,
    MinusX,
    PlusZ,
    MinusZ,
}

/// The outward faces of a box of `size` standing at `at` on y = 0, turned `yaw` degrees about
/// y; `material` gives each face's material and emission.
fn standing_box(at: Vec3, size: Vec3, yaw: f32, material: impl Fn(BoxFace) -> (u32, Rgb)) -> Vec<Polygon> {
    let v = Vec3::new;
    let (s, c) = yaw.to_radians().sin_cos();
    let turn = |p: Vec3| v(p.x * c + p.z * s, p.y, -p.x * s + p.z * c);
    let h = size * 0.5;
    [
        (BoxFace::PlusZ, v(0.0, h.y, h.z), v(h.x, 0.0, 0.0), v(0.0, h.y, 0.0), Vec3::Z),
        (BoxFace::MinusZ, v(0.0, h.y, -h.z), v(h.x, 0.0, 0.0), v(0.0, h.y, 0.0), Vec3::NEG_Z),
        (BoxFace::Top, v(0.0, size.y, 0.0), v(h.x, 0.0, 0.0), v(0.0, 0.0, h.z), Vec3::Y),
        (BoxFace::PlusX, v(h.x, h.y, 0.0), v(0.0, h.y, 0.0), v(0.0, 0.0, h.z), Vec3::X),
        (BoxFace::MinusX, v(-h.x, h.y, 0.0), v(0.0, h.y, 0.0), v(0.0, 0.0, h.z), Vec3::NEG_X),
    ]
    .into_iter()
    .map(|(face, centre, u, w, n)| {
        let (m, e) = material(face);
        rect(at + turn(centre), turn(u), turn(w), turn(n), m, e)
    })
    .collect()
}

/// A lamp over a floor and one glossy slab (α = 500) standing on it, seen as in `cube-slabs`:
/// the slab mirrors the lamp onto the floor in front of it, and the camera sees that floor both
/// directly and in the slab.
fn slab_on_a_floor() -> Scene {
    let v = Vec3::new;
    let mut glossy = Material::lambertian("slab", Rgb::splat(0.1));
    glossy.specular = Rgb::splat(0.6);
    glossy.exponent = 500.0;
    let mut polygons = vec![
        rect(v(0.0, 0.0, 0.0), v(3.0, 0.0, 0.0), v(0.0, 0.0, 3.0), Vec3::Y, 0, Rgb::BLACK),
        rect(v(0.0, 3.49, 0.0), v(0.6, 0.0, 0.0), v(0.0, 0.0, 0.6), Vec3::NEG_Y, 2, Rgb::splat(25.0)),
    ];
    // The slab: 1.6 x 1.1 x 0.08, turned 70° about y, its broad faces glossy.
    polygons.extend(standing_box(v(-1.7, 0.0, -0.6), v(1.6, 1.1, 0.08), 70.0, |face| {
        (if face == BoxFace::PlusZ || face == BoxFace::MinusZ { 1 } else { 0 }, Rgb::BLACK)
    }));
    room(
        polygons,
        vec![
            Material::lambertian("floor", Rgb::splat(0.55)),
            glossy,
            Material::lambertian("lamp", Rgb::BLACK),
        ],
        Camera::look_at(v(0.3, 1.9, 2.8), v(0.0, 0.6, -0.5), Vec3::Y, 60f32.to_radians()),
    )
}

/// `scene` at 64x64 with the default preset, and its 1024-spp reference.
fn ours_and_reference(scene: &Scene) -> (Image, Image) {
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let ours = render_scene(scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 64, height: 64, spp: 1024, seed: 5, max_depth: 16 };
    (ours.image, common::path_traced(scene, &params).0)
}

#[test]
fn a_glossy_slab_throws_the_lamp_onto_the_floor_at_its_foot() {
    // Before the glossy-contact fixes (README, Accuracy) the slab's lower half and the floor in
    // front of it came out at 0.74 of the reference, the whole image at 0.96, relative RMSE 0.17
    // (now 0.93, 0.99 and 0.07).
    let (ours, reference) = ours_and_reference(&slab_on_a_floor());
    let region = |im: &Image| im.crop((0, 32), (16, 48)).mean_luminance();
    let near = region(&ours) / region(&reference);
    let ratio = ours.mean_luminance() / reference.mean_luminance();
    let rmse = trirad::render::relative_rmse(&ours, &reference);
    eprintln!("slab on a floor: foot region {near:.3}, mean ratio {ratio:.4}, rel RMSE {rmse:.4}");
    assert!((0.85..1.1).contains(&near), "the slab's foot and the floor before it: {near}");
    assert!((ratio - 1.0).abs() < 0.03, "mean ratio {ratio}");
    assert!(rmse < 0.1, "relative RMSE {rmse}");
}

#[test]
fn a_furnace_room_with_a_box_and_a_slab_in_it_is_uniform() {
    // Every surface emits 1 and reflects 0.5, so the radiance is 2 everywhere however the box and
    // the slab hide parts of the room from each other: what visibility takes from one link the
    // occluder's own link must give back.
    let v = Vec3::new;
    let e = Rgb::splat(1.0);
    let mut polygons = common::box_faces(v(-3.0, 0.0, -3.0), v(3.0, 3.5, 3.0), 0, e);
    polygons.extend(standing_box(Vec3::ZERO, Vec3::splat(1.5), 30.0, |_| (0, e)));
    polygons.extend(standing_box(v(-1.7, 0.0, -0.6), v(1.6, 1.1, 0.08), 70.0, |_| (0, e)));
    let scene = room(
        polygons,
        vec![Material::lambertian("furnace", Rgb::splat(0.5))],
        Camera::look_at(v(0.3, 1.9, 2.8), v(0.0, 0.6, -0.5), Vec3::Y, 60f32.to_radians()),
    );
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let img = render_scene(&scene, &settings, &Silent).expect("render").image;
    let mut dev: Vec<f32> = img.pixels.iter().map(|p| (p.mean() - 2.0).abs() / 2.0).collect();
    dev.sort_by(f32::total_cmp);
    let mean = img.pixels.iter().map(|p| p.mean()).sum::<f32>() / img.pixels.len() as f32;
    let p95 = dev[dev.len() * 95 / 100];
    eprintln!(
        "furnace room: mean {mean:.4}, 95th-percentile deviation {p95:.4}, worst {:.4}",
        dev[dev.len() - 1]
    );
    // Measured 1.9935; 1.9889, which fails, when `normal` probed every element link with 16
    // visibility rays (README, Accuracy).
    assert!((mean / 2.0 - 1.0).abs() < 0.005, "mean {mean}, within 0.5% of 2");
    assert!(p95 < 0.02, "95% of pixels within 2%: {p95}");
}

/// A lamp over a floor and a box standing on it, the camera before the box's lit face: the
/// face's lower half sees mostly the floor in front of it.
fn box_on_a_floor() -> Scene {
    let v = Vec3::new;
    let mut polygons = vec![
        rect(v(0.0, 0.0, 0.0), v(3.0, 0.0, 0.0), v(0.0, 0.0, 3.0), Vec3::Y, 0, Rgb::BLACK),
        rect(v(0.0, 2.5, 1.2), v(0.5, 0.0, 0.0), v(0.0, 0.0, 0.5), Vec3::NEG_Y, 1, Rgb::splat(25.0)),
    ];
    polygons.extend(standing_box(Vec3::ZERO, Vec3::splat(1.0), 0.0, |_| (0, Rgb::BLACK)));
    room(
        polygons,
        vec![Material::lambertian("white", Rgb::splat(0.7)), Material::lambertian("lamp", Rgb::BLACK)],
        Camera::look_at(v(0.0, 0.5, 2.6), v(0.0, 0.3, 0.0), Vec3::Y, 40f32.to_radians()),
    )
}

#[test]
fn a_box_face_at_its_foot_sees_the_lit_floor_before_it() {
    // The floor's centre lies under the box, behind the face's plane: the disk estimate of the
    // pair was 0, so the face kept one link to the whole floor, whose average radiance is a
    // third of what lies before the face. The lower half of the face came out at 0.68 of the
    // reference, relative RMSE 0.18 (now 0.98 and 0.03). The floor elements the box stands on
    // are partly under it: gathering as their exposed part (not their whole area, a third of it
    // dark) takes the RMSE from 0.048 to 0.030.
    let (ours, reference) = ours_and_reference(&box_on_a_floor());
    let region = |im: &Image| im.crop((16, 24), (48, 44)).mean_luminance();
    let foot = region(&ours) / region(&reference);
    let rmse = trirad::render::relative_rmse(&ours, &reference);
    eprintln!("box on a floor: lower face {foot:.3}, rel RMSE {rmse:.4}");
    assert!((0.95..1.05).contains(&foot), "the box face's lower half: {foot}");
    assert!(rmse < 0.04, "relative RMSE {rmse}");
}

#[test]
fn a_floor_under_a_square_lamp_reads_the_analytic_point_form_factor_at_every_pixel() {
    // The lamp's direct light is sampled at each pixel's own point, not taken from the element
    // mesh: with nothing else in the scene a pixel is rho F(x) L, F the point-to-square form
    // factor, however coarse the floor's elements.
    let v = Vec3::new;
    let (le, rho) = (5.0f32, 0.5f32);
    let floor = rect(Vec3::ZERO, v(1.0, 0.0, 0.0), v(0.0, 0.0, 1.0), Vec3::Y, 0, Rgb::BLACK);
    let lamp_c = v(0.3, 0.6, -0.2);
    let lamp = rect(lamp_c, v(0.25, 0.0, 0.0), v(0.0, 0.0, 0.25), Vec3::NEG_Y, 1, Rgb::splat(le));
    let lamp_corners: Vec<Vec3> = lamp.corners().to_vec();
    let camera = Camera::look_at(v(0.0, 3.0, 0.01), Vec3::ZERO, Vec3::Y, 30f32.to_radians());
    let scene = room(
        vec![floor, lamp],
        vec![Material::lambertian("floor", Rgb::splat(rho)), Material::lambertian("lamp", Rgb::BLACK)],
        camera.clone(),
    );
    let n = 64u32;
    let settings = RenderSettings { width: n, height: n, ..RenderSettings::default() };
    let out = render_scene(&scene, &settings, &Silent).expect("render");
    let (mut worst, mut squares, mut checked) = (0.0f32, 0.0f32, 0);
    for y in 0..n {
        for x in 0..n {
            // The analytic value averaged over the pixel's footprint on the floor (4 x 4 points);
            // pixels that see the lamp or leave the floor are skipped.
            let mut sum = 0.0f32;
            let mut inside = true;
            for s in 0..16u32 {
                let sx = (x as f32 + ((s % 4) as f32 + 0.5) / 4.0) / n as f32;
                let sy = (y as f32 + ((s / 4) as f32 + 0.5) / 4.0) / n as f32;
                let d = camera.ray_direction(sx, sy, 1.0);
                let p = camera.position + d * (-camera.position.y / d.y);
                let q = camera.position + d * ((lamp_c.y - camera.position.y) / d.y);
                let behind_lamp = (q.x - lamp_c.x).abs() < 0.27 && (q.z - lamp_c.z).abs() < 0.27;
                inside &= p.x.abs() < 0.95 && p.z.abs() < 0.95 && !behind_lamp;
                let f = trirad::geometry::form_factor::form_factor_point_polygon(
                    p,
                    Vec3::Y,
                    &lamp_corners,
                    Vec3::NEG_Y,
                );
                sum += rho * f * le / 16.0;
            }
            if !inside {
                continue;
            }
            let got = out.image.get(x, y).mean();
            worst = worst.max((got / sum - 1.0).abs());
            squares += (got / sum - 1.0).powi(2);
            checked += 1;
        }
    }
    let rms = (squares / checked as f32).sqrt();
    eprintln!("floor under a lamp: {checked} pixels, relative error rms {rms:.4}, worst {worst:.4}");
    assert!(checked > 1000, "{checked} pixels checked");
    // The pixel takes the form factor at the centroid of its four jittered samples, which strays
    // from the footprint's mean where the form factor changes fastest.
    assert!(rms < 0.006, "rms {rms}");
    assert!(worst < 0.025, "worst pixel {worst}");
}

#[test]
fn pixels_on_a_lamp_edge_read_the_lamp_covering_them() {
    // A lamp seen directly, its edges at odd fractions of a pixel. A pixel whose first samples
    // all miss a sliver of lamp used to read 0; each pixel must read the lamp's radiance times
    // the fraction of it the lamp covers, counted here on a 64 x 64 grid per pixel. Without the
    // neighbours' hint `draft` was off by 0.35 rms, 0.98 at worst (now 0.014 and 0.039).
    let v = Vec3::new;
    let le = 20.0f32;
    let lamp = rect(v(0.013, -0.021, 0.0), v(0.61, 0.0, 0.0), v(0.0, 0.43, 0.0), Vec3::Z, 0, Rgb::splat(le));
    let scene = room(
        vec![lamp],
        vec![Material::lambertian("lamp", Rgb::BLACK)],
        Camera::look_at(v(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 30f32.to_radians()),
    );
    let n = 32u32;
    let tracer = Tracer::new(&scene);
    // The pixels the lamp's edges cross, with the share of each it covers.
    let g = 64u32;
    let edges: Vec<(usize, f32)> = (0..n * n)
        .filter_map(|i| {
            let (x, y) = (i % n, i / n);
            let hits = (0..g * g)
                .filter(|s| {
                    let sx = (x as f32 + ((s % g) as f32 + 0.5) / g as f32) / n as f32;
                    let sy = (y as f32 + ((s / g) as f32 + 0.5) / g as f32) / n as f32;
                    let dir = scene.camera.ray_direction(sx, sy, 1.0);
                    tracer.intersect(scene.camera.position, dir, 0.0).is_some()
                })
                .count();
            (hits > 0 && hits < (g * g) as usize).then(|| (i as usize, hits as f32 / (g * g) as f32))
        })
        .collect();
    assert!(edges.len() > 40, "the lamp's edges cross pixels");
    for quality in [Quality::Draft, Quality::Normal, Quality::High] {
        let settings =
            RenderSettings { width: n, height: n, params: quality.params(), ..RenderSettings::default() };
        let img = render_scene(&scene, &settings, &Silent).expect("render").image;
        let errors: Vec<f32> = edges.iter().map(|&(i, cover)| img.pixels[i].mean() / le - cover).collect();
        let rms = (errors.iter().map(|e| f64::from(e * e)).sum::<f64>() / errors.len() as f64).sqrt();
        let worst = errors.iter().fold(0.0f32, |w, e| w.max(e.abs()));
        eprintln!("{quality:?}: {} edge pixels, coverage error rms {rms:.4}, worst {worst:.4}", edges.len());
        assert!(rms < 0.03 && worst < 0.1, "{quality:?}: coverage error rms {rms}, worst {worst}");
    }
}

/// A corridor 2 wide, 2 high and 7 long, lit by a strip lamp on the ceiling at its far end, seen
/// from its near end: the walls by the camera get their light mostly from the walls' far parts,
/// bright by the lamp, and those are centres metres away while their near ends touch.
fn lamp_at_the_end_of_a_corridor() -> Scene {
    let v = Vec3::new;
    let mut polygons = common::box_faces(v(-1.0, 0.0, 0.0), v(1.0, 2.0, 7.0), 0, Rgb::BLACK);
    polygons.push(rect(
        v(0.0, 1.999, 0.5),
        v(0.6, 0.0, 0.0),
        v(0.0, 0.0, 0.3),
        Vec3::NEG_Y,
        1,
        Rgb::splat(20.0),
    ));
    room(
        polygons,
        vec![Material::lambertian("white", Rgb::splat(0.7)), Material::lambertian("lamp", Rgb::BLACK)],
        Camera::look_at(v(0.0, 1.0, 6.8), v(0.0, 1.0, 0.0), Vec3::Y, 70f32.to_radians()),
    )
}

#[test]
fn a_corridor_wall_far_from_its_lamp_is_not_lit_as_if_the_light_were_spread_evenly() {
    // The disk estimate of a wall piece running from the receiver far down the corridor sees
    // its centre metres away and a small form factor, so the links kept it whole and read its
    // light, bright at the lamp's end, as spread evenly: the walls by the camera came out at
    // 1.23 of the reference, relative RMSE 0.14 (now 1.14 and 0.09; what is left is the
    // piecewise-constant radiance of the walls' elements along their steep gradient, which
    // lower `feps` buys down, README, Accuracy).
    let (ours, reference) = ours_and_reference(&lamp_at_the_end_of_a_corridor());
    let side =
        |im: &Image| im.crop((0, 8), (10, 56)).mean_luminance() + im.crop((54, 8), (64, 56)).mean_luminance();
    let near = side(&ours) / side(&reference);
    let rmse = trirad::render::relative_rmse(&ours, &reference);
    let blocks = trirad::render::relative_rmse(&ours.block_means(8), &reference.block_means(8));
    eprintln!("corridor: near walls {near:.3}, rel RMSE {rmse:.4}, block {blocks:.4}");
    assert!(near < 1.19, "the walls by the camera: {near}");
    assert!(rmse < 0.12, "relative RMSE {rmse}");
}

#[test]
fn a_white_room_lit_by_one_lamp_keeps_the_light_its_lamp_gives() {
    // An empty room, walls reflecting 0.9, one lamp under the ceiling: each link from a large
    // source gave every element the source's area average, though its near part counts most,
    // and some 0.3% a bounce went astray: the image came out at 0.961 of the path tracer's mean
    // (now 0.994: each element weighs the source's children by their form factors from it).
    let v = Vec3::new;
    let mut polygons = common::box_faces(v(-2.0, 0.0, -3.0), v(2.0, 2.5, 3.0), 0, Rgb::BLACK);
    polygons.push(rect(
        v(0.0, 2.49, -0.5),
        v(0.35, 0.0, 0.0),
        v(0.0, 0.0, 0.35),
        Vec3::NEG_Y,
        1,
        Rgb::splat(20.0),
    ));
    let scene = room(
        polygons,
        vec![Material::lambertian("white", Rgb::splat(0.9)), Material::lambertian("lamp", Rgb::BLACK)],
        Camera::look_at(v(-1.75, 1.1, 0.9), v(-1.3, 0.5, -2.2), Vec3::Y, 60f32.to_radians()),
    );
    let settings = RenderSettings { width: 48, height: 48, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render").image;
    // Paths deep enough for a room that keeps nine tenths of its light at each bounce.
    let params = ReferenceParams { width: 48, height: 48, spp: 1024, seed: 5, max_depth: 400 };
    let (reference, _) = common::path_traced(&scene, &params);
    let ratio = ours.mean_luminance() / reference.mean_luminance();
    eprintln!("white room: mean ratio {ratio:.4}");
    assert!((ratio - 1.0).abs() < 0.015, "mean ratio {ratio}");
}

#[test]
fn a_half_hidden_pair_of_squares_is_seen_half_with_little_spread_over_seeds() {
    // Two unit squares a metre apart, facing, and between them a wall over the half x < 0 of
    // the middle plane: a segment passes when its ends' x sum to 0 or more, half of them. With
    // the far end's points uniform, `normal`'s 36 rays spread the estimate by 0.069 over 64
    // seeds (0.047 with both ends stratified), and the refinement's choices (subdivide, keep,
    // which parts are in shadow) moved with it.
    let v = Vec3::new;
    let lamb = Material::lambertian("m", Rgb::splat(0.5));
    let near = rect(v(0.0, 0.0, 0.0), v(0.5, 0.0, 0.0), v(0.0, 0.5, 0.0), Vec3::Z, 0, Rgb::BLACK);
    let far = rect(v(0.0, 0.0, 1.0), v(0.5, 0.0, 0.0), v(0.0, 0.5, 0.0), -Vec3::Z, 0, Rgb::BLACK);
    let wall = rect(v(-1.0, 0.0, 0.5), v(1.0, 0.0, 0.0), v(0.0, 2.0, 0.0), Vec3::Z, 0, Rgb::BLACK);
    let scene = room(
        vec![near.clone(), far.clone(), wall],
        vec![lamb],
        Camera::look_at(v(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 30f32.to_radians()),
    );
    let tracer = Tracer::new(&scene);
    let (a, b) = (PatchGeom::root(0, &near), PatchGeom::root(1, &far));
    let rays = Quality::Normal.params().visibility_rays;
    let estimates: Vec<f32> =
        (1..=64).map(|seed| trirad::solver::estimate::visibility(&tracer, &a, &b, rays, seed)).collect();
    let mean = estimates.iter().sum::<f32>() / estimates.len() as f32;
    let spread = (estimates.iter().map(|e| (e - mean).powi(2)).sum::<f32>() / estimates.len() as f32).sqrt();
    eprintln!("visible fraction over 64 seeds: mean {mean:.4}, standard deviation {spread:.4}");
    assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
    assert!(spread < 0.055, "standard deviation over seeds {spread}");
}

/// View importance: a close-up of one slab of the cube-and-slabs room refines what the camera
/// can see, by the eye or one bounce, to the same bounds, and the rest coarser. Its image stays
/// within 2% of the image refined for every camera, from at most two thirds of the triples.
#[test]
fn a_close_up_refined_for_its_camera_needs_fewer_triples_for_the_same_image() {
    let scene = load_slice(samples::get("cube-slabs").expect("sample")).expect("import");
    let camera = Camera::look_at(Vec3::new(-0.5, 1.1, 0.7), Vec3::new(-1.7, 0.45, -0.6), Vec3::Y, 0.45);
    let mut settings =
        RenderSettings { width: 64, height: 64, camera: Some(camera), ..RenderSettings::default() };
    settings.params = Quality::Normal.params();
    let everywhere = render_scene(&scene, &settings, &Silent).expect("render");
    settings.params.importance = trirad::solver::ImportanceMode::View;
    let viewed = render_scene(&scene, &settings, &Silent).expect("render");
    let (all, seen) = (everywhere.stats.triples, viewed.stats.triples);
    let d = trirad::render::relative_rmse(&viewed.image, &everywhere.image);
    eprintln!("triples {all} -> {seen}, image {d:.4} apart");
    assert!(seen * 3 <= all * 2, "triples {all} -> {seen}");
    assert!(d < 0.02, "the close-up refined for its camera is {d} from the one refined for any");
}
