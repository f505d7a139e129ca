//! Glossy rooms against the path tracer: the scenes of `scenes/glossy/` (written by
//! `scenes/make_scenes.py`), where glossy surfaces see each other and stand on one another.

mod common;

use std::path::Path;

use glam::Vec3;
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::reference::ReferenceParams;
use trirad::scene::{load_path, Camera, Material, Polygon, Scene};
use trirad::solver::Silent;
use trirad::Rgb;

/// Scene `name` of `scenes/glossy/`.
fn suite_scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/glossy").join(format!("{name}.gltf"));
    load_path(&path).expect("the scene loads")
}

#[test]
fn a_lambertian_box_on_a_glossy_floor_is_lit_as_the_path_tracer_lights_it() {
    // The Cornell box with a glossy floor (α = 300) and a glossy tall box (α = 30). The short
    // box's front face sees, in the floor, the open front of the room and its own mirror image.
    // Near the contact line no refinement resolves the floor's lobe; blurring the lobe to the
    // patches' size there made the floor reflect into the face like a diffuse reflector of
    // albedo ρs (the face came out 1.63 times the path tracer's at `normal` and at `high`), and
    // leaving out the triples from the face to itself lost its own mirror image. Before, the
    // whole image erred 0.095 against the path tracer.
    let scene = suite_scene("cornell-glossy");
    let settings = RenderSettings { width: 128, height: 128, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 128, height: 128, spp: 256, seed: 3, max_depth: 32 };
    let (reference, variance) = common::path_traced(&scene, &params);
    // As `trirad compare --region 66,88,96,108`.
    let face = |image: &trirad::render::Image| image.crop((66, 88), (96, 108)).mean_luminance();
    let ratio = face(&ours.image) / face(&reference);
    let rmse = common::rel_rmse_denoised(&ours.image, &reference, &variance);
    eprintln!("cornell-glossy: rel RMSE {rmse:.4}, short box face over the path tracer's {ratio:.3}");
    // Measured 1.01 here: 0.93 while a floor straddling the face's plane was linked coarse (see
    // `a_box_on_a_glossy_floor_that_runs_under_it_gets_the_floors_reflection`), 1.18 while a
    // wall's points crowded the lobe estimate's kernel by the contact line (the next test).
    assert!(ratio > 0.7 && ratio < 1.3, "the short box's face over the path tracer's {ratio}");
    // Measured 0.041 (0.049 before the contact-line fixes, 0.095 before the lobe was averaged
    // over the patches).
    assert!(rmse < 0.065, "relative RMSE {rmse}");
}

#[test]
fn two_glossy_walls_facing_each_other_agree_with_the_path_tracer() {
    // The Cornell box with its red and green walls glossy (α = 200): each wall reflects the
    // other, and itself through the other, the interreflection the triples must carry.
    let scene = suite_scene("facing-walls");
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 64, height: 64, spp: 512, seed: 4, max_depth: 32 };
    let a = common::against_path_tracer(&scene, &ours.image, &params);
    eprintln!("facing-walls: rel RMSE {:.4} (raw {:.4}), mean ratio {:.3}", a.rmse, a.raw, a.ratio);
    assert!(a.rmse < 0.09, "relative RMSE {}", a.rmse);
    assert!((a.ratio - 1.0).abs() < 0.04, "mean ratio {}", a.ratio);
}

#[test]
fn the_face_by_a_glossy_floor_does_not_depend_on_the_seed() {
    // The short box's face on cornell-glossy's floor at `normal`, 64x64, seeds 1 and 2. Each
    // unresolved triple's lobe is a 16-sample estimate; where a wall stands on the floor, points
    // drawn by area on the wall put the kernel's 1/r² into the few beside the contact line, and
    // one triple could come out a hundred times its mean: the face was 1.17 times the path
    // tracer's at seed 1 and 0.92 at seed 2. Directions drawn over the wall's solid angle there
    // (and k's strata shuffled against i's) made both 0.91-0.92, and the contact-line fixes of
    // the floor straddling the face's plane 0.98-0.985.
    let scene = suite_scene("cornell-glossy");
    let face = |image: &trirad::render::Image| image.crop((33, 44), (48, 54)).mean_luminance();
    let params = ReferenceParams { width: 64, height: 64, spp: 512, seed: 5, max_depth: 32 };
    let (reference, _) = common::path_traced(&scene, &params);
    let ratios: Vec<f32> = [1u64, 2]
        .iter()
        .map(|&seed| {
            let mut settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
            settings.params.seed = seed;
            face(&render_scene(&scene, &settings, &Silent).expect("render").image) / face(&reference)
        })
        .collect();
    eprintln!("face over the path tracer's, seeds 1 and 2: {ratios:?}");
    assert!((ratios[0] - ratios[1]).abs() < 0.08, "seeds 1 and 2: {ratios:?}");
    assert!(ratios.iter().all(|r| (0.75..1.15).contains(r)), "{ratios:?}");
}

/// The quad `c ± u ± v` facing `normal`.
fn rect(c: Vec3, u: Vec3, v: Vec3, normal: Vec3, material: u32, emission: Rgb) -> Polygon {
    let mut corners = [c - u - v, c + u - v, c + u + v, c - u + v];
    if u.cross(v).dot(normal) < 0.0 {
        corners.reverse();
    }
    common::quad(corners, material, emission)
}

/// A white box (or, without `boxed`, a lone wall: its front face) standing on a near-mirror
/// floor (α = 300, no diffuse part) that runs on under and behind it, lit by a ceiling over the
/// floor in front; the ratio of the front face's mean to the path tracer's, at 64x64 `normal`.
fn face_over_the_floor(boxed: bool) -> f32 {
    let (x, y, z) = (Vec3::X, Vec3::Y, Vec3::Z);
    let mut floor = Material::lambertian("floor", Rgb::BLACK);
    floor.specular = Rgb::splat(0.5);
    floor.exponent = 300.0;
    let materials =
        vec![Material::lambertian("white", Rgb::splat(0.7)), floor, Material::lambertian("lamp", Rgb::BLACK)];
    let mut polygons = vec![
        rect(Vec3::new(0.0, 0.0, 0.5), x * 1.5, z * 1.5, y, 1, Rgb::BLACK),
        rect(Vec3::new(0.0, 1.0, 1.0), x * 1.5, z, -y, 2, Rgb::splat(1.0)),
    ];
    // The box [-0.5, 0.5] x [0, 0.6] x [-1, 0], its five faces but the bottom.
    let (c, h) = (Vec3::new(0.0, 0.3, -0.5), Vec3::new(0.5, 0.3, 0.5));
    for (axis, span) in [(z, [x * h.x, y * h.y]), (x, [y * h.y, z * h.z]), (y, [x * h.x, z * h.z])] {
        for side in [1.0f32, -1.0] {
            if (axis == y && side < 0.0) || (!boxed && (axis != z || side < 0.0)) {
                continue;
            }
            let n = axis * side;
            polygons.push(rect(c + n * h.dot(axis), span[0], span[1], n, 0, Rgb::BLACK));
        }
    }
    let camera = Camera::look_at(Vec3::new(0.0, 0.5, 2.5), Vec3::new(0.0, 0.3, 0.0), y, 40f32.to_radians());
    let scene = Scene::new(polygons, materials, camera);
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let ours = render_scene(&scene, &settings, &Silent).expect("render");
    let params = ReferenceParams { width: 64, height: 64, spp: 512, seed: 6, max_depth: 16 };
    let (reference, _) = common::path_traced(&scene, &params);
    // The front face's pixels, two in from its projected edges.
    let (x0, y0) = common::project(&scene.camera, Vec3::new(-0.5, 0.6, 0.0), 64, 64);
    let (x1, y1) = common::project(&scene.camera, Vec3::new(0.5, 0.0, 0.0), 64, 64);
    let (lo, hi) =
        ((x0.ceil() as u32 + 2, y0.ceil() as u32 + 2), (x1.floor() as u32 - 2, y1.floor() as u32 - 2));
    let face = |image: &trirad::render::Image| image.crop(lo, hi).mean_luminance();
    face(&ours.image) / face(&reference)
}

#[test]
fn a_box_on_a_glossy_floor_that_runs_under_it_gets_the_floors_reflection() {
    // The box's front face sees the ceiling in the floor. The floor straddles the face's plane,
    // and a reflector that does was linked with the face while coarse, its narrow lobe taken at
    // the centre reading little of what its front part reflects; by the contact line, where
    // the pieces keep straddling, the part under the box (enclosed, unlit) was counted hidden
    // twice, from the ceiling and from the face. Face over the path tracer's: 0.847 with
    // neither fixed, 0.958 split to 16 Aeps from the line, 0.984 split to 4 Aeps with the
    // ceiling's visibility taken from the floor's exposed part.
    let ratio = face_over_the_floor(true);
    eprintln!("the box's face over the path tracer's: {ratio:.3}");
    assert!((0.97..1.03).contains(&ratio), "the box's face over the path tracer's: {ratio}");
}

#[test]
fn a_wall_on_a_glossy_floor_that_runs_behind_it_gets_the_floors_reflection() {
    // The same floor behind a lone wall: nothing enclosed, lit on both sides of the wall's
    // plane. The face over the path tracer's: 0.855 unsplit, 0.961 split to 16 Aeps from the
    // contact line (the wall's foot caught a third to a half of the floor's light there),
    // 0.996 split to 4 Aeps.
    let ratio = face_over_the_floor(false);
    eprintln!("the wall's face over the path tracer's: {ratio:.3}");
    assert!((0.98..1.02).contains(&ratio), "the wall's face over the path tracer's: {ratio}");
}

/// How much the rows of a strip swing from row to row: the RMS of the second difference of the
/// rows' mean luminance over `columns`, down `rows`, over their mean.
fn row_swing(
    image: &trirad::render::Image,
    columns: std::ops::Range<u32>,
    rows: std::ops::Range<u32>,
) -> f32 {
    let means: Vec<f32> =
        rows.map(|y| image.crop((columns.start, y), (columns.end, y + 1)).mean_luminance()).collect();
    let mean = means.iter().sum::<f32>() / means.len() as f32;
    let second: Vec<f32> = means.windows(3).map(|w| w[1] - 0.5 * (w[0] + w[2])).collect();
    (second.iter().map(|d| d * d).sum::<f32>() / second.len() as f32).sqrt() / mean
}

#[test]
fn a_glossy_wall_seen_at_grazing_reflects_a_smooth_band_not_a_comb() {
    // facing-walls' green wall (α = 200) seen at grazing reflects the red wall and the back
    // wall. Read at each source piece's centre, the lobe's sum over the pieces swelled and
    // shrank as the mirror direction swept across their centres, row by row: horizontal
    // stripes two pixels apart. Measured as the RMS of each row's second difference down the
    // wall (columns 114-121, rows 30-95 at 128x128 `draft`) over the rows' mean: 0.0085-0.0090
    // over seeds 1-3 with the lobe read at the centres, 0.0024-0.0032 with its mean over each
    // piece's quarters; the path tracer's 2048 samples a pixel leave 0.015 of noise in it.
    let scene = suite_scene("facing-walls");
    let mut settings = RenderSettings { width: 128, height: 128, ..RenderSettings::default() };
    settings.params = trirad::solver::Quality::Draft.params();
    let image = render_scene(&scene, &settings, &Silent).expect("render").image;
    let comb = row_swing(&image, 114..122, 30..96);
    eprintln!("facing-walls' green wall: row-to-row comb {comb:.4} of its mean");
    assert!(comb < 0.005, "the reflection's rows swing by {comb} of their mean");
}

#[test]
fn a_coarse_first_pass_weighs_the_second_as_a_full_one_does() {
    // The first of the two refinement passes only weighs the second's sources by its solution.
    // Refined to the second's tolerances it took 0.52-0.62 of the glossy rooms' refinement time
    // at `normal`; at ten times them the second pass must refine, and the image come out, as
    // before.
    use trirad::render::relative_rmse;
    let scene = suite_scene("facing-walls");
    let render = |first_pass_tolerance: f32| {
        let mut settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
        settings.params = trirad::solver::Quality::Draft.params();
        settings.params.first_pass_tolerance = first_pass_tolerance;
        render_scene(&scene, &settings, &Silent).expect("render")
    };
    let (full, coarse) = (render(1.0), render(trirad::solver::Quality::Draft.params().first_pass_tolerance));
    let triples = coarse.stats.triples as f32 / full.stats.triples as f32;
    let pixels = relative_rmse(&coarse.image, &full.image);
    let blocks = relative_rmse(&coarse.image.block_means(16), &full.image.block_means(16));
    eprintln!(
        "coarse first pass: triples {triples:.4} of the full one's, image {pixels:.4}, blocks {blocks:.5}"
    );
    assert!((triples - 1.0).abs() < 0.02, "the second pass made {triples} of the triples");
    assert!(pixels < 0.01 && blocks < 0.002, "the images differ by {pixels} (blocks {blocks})");
}

#[test]
fn a_wall_beside_a_glossy_wall_is_lit_smoothly_across_its_elements() {
    // facing-walls' back wall by the glossy red wall (α = 200) gets the lamp's reflection in it,
    // which moves down the red wall as the receiving point does. Each piece of the red wall
    // brings its radiance toward the whole element; weighed per pixel by its own form factor,
    // the light of the bright piece above an element faded toward the element's foot and came
    // back at the next one: a sawtooth down the wall. Measured as the RMS of the rows' second
    // difference over their mean (columns 14-16, rows 15-42 at 64x64 `normal`): 0.049 with each
    // piece's own form factor, 0.019 with the pieces sharing their summed one; 0.026 in the
    // path tracer's image at 4096 samples a pixel.
    let scene = suite_scene("facing-walls");
    let settings = RenderSettings { width: 64, height: 64, ..RenderSettings::default() };
    let image = render_scene(&scene, &settings, &Silent).expect("render").image;
    let saw = row_swing(&image, 14..17, 15..43);
    eprintln!("facing-walls' back wall by the red wall: row-to-row {saw:.4} of its mean");
    assert!(saw < 0.032, "the wall's rows swing by {saw} of their mean");
}
