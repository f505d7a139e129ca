//! The extremes of `docs/CONTRACTS.md` ("Extremes the solver must survive"), each with a scene that
//! exercises it and an assertion on the result: near-mirror exponents, grazing views and lights,
//! patches touching along an edge or at a corner, scene scale, reflectance near 1 in a closed
//! room, emission over twelve decades, the smallest Aeps and the element/triple limits, a single
//! triangle, no emitter, an emitter that sees nothing, determinism, and seeded random small
//! scenes under rotations by right angles (exact invariance). The proptest properties over
//! random scenes and parameters are in tests/properties.rs; the memory bound in tests/memory.rs.

mod common;

use glam::Vec3;
use trirad::brdf::max_glossy_albedo;
use trirad::pipeline::{render_scene, RenderError, RenderOutput, RenderSettings};
use trirad::render::{relative_rmse, Image};
use trirad::sampling::Rng;
use trirad::scene::{load_slice, samples, Camera, Material, MaterialId, Polygon, Scene};
use trirad::solver::{Quality, Silent, SolveError, SolverParams};
use trirad::Rgb;

fn v(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z)
}

fn cornell() -> Scene {
    load_slice(samples::get("cornell").expect("sample exists")).expect("sample loads")
}

fn scene(polygons: Vec<Polygon>, materials: Vec<Material>, camera: Camera) -> Scene {
    Scene::new(polygons, materials, camera)
}

fn settings(size: u32, quality: Quality) -> RenderSettings {
    RenderSettings { width: size, height: size, params: quality.params(), ..RenderSettings::default() }
}

fn render(scene: &Scene, settings: &RenderSettings) -> RenderOutput {
    render_scene(scene, settings, &Silent).expect("render")
}

fn glossy(name: &str, diffuse: f32, specular: f32, exponent: f32) -> Material {
    let mut m = Material::lambertian(name, Rgb::splat(diffuse));
    m.specular = Rgb::splat(specular);
    m.exponent = exponent;
    m
}

/// A black, non-reflecting material for lamps.
fn lamp_material() -> Material {
    Material::lambertian("lamp", Rgb::BLACK)
}

/// The axis-aligned square of side `2 h` centred on `c` in the plane normal to `axis` (0 = x,
/// 1 = y, 2 = z), facing `+axis` when `up`, else `-axis`.
fn square(c: Vec3, h: f32, axis: usize, up: bool, material: u32, emission: Rgb) -> Polygon {
    let (a, b) = match axis {
        0 => (Vec3::Y, Vec3::Z),
        1 => (Vec3::Z, Vec3::X),
        _ => (Vec3::X, Vec3::Y),
    };
    let mut corners = [c - a * h - b * h, c + a * h - b * h, c + a * h + b * h, c - a * h + b * h];
    if !up {
        corners.reverse();
    }
    common::quad(corners, material, emission)
}

fn all_finite_nonneg(img: &Image) -> bool {
    img.pixels.iter().all(|p| p.is_finite() && p.r >= 0.0 && p.g >= 0.0 && p.b >= 0.0)
}

fn all_finite(img: &Image) -> bool {
    img.pixels.iter().all(|p| p.is_finite())
}

fn max_value(img: &Image) -> f32 {
    img.pixels.iter().map(|p| p.max_channel()).fold(0.0, f32::max)
}

fn mean_value(img: &Image) -> f32 {
    img.pixels.iter().map(|p| p.mean()).sum::<f32>() / img.pixels.len() as f32
}

/// Relative RMSE without the clamp to 1 of `relative_rmse` (emitters here are far above 1).
fn rel_rmse_raw(a: &Image, b: &Image) -> f32 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (mut se, mut mean) = (0.0f64, 0.0f64);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let d = *p - *q;
        se += ((d.r * d.r + d.g * d.g + d.b * d.b) / 3.0) as f64;
        mean += q.mean() as f64;
    }
    let n = a.pixels.len() as f64;
    ((se / n).sqrt() / (mean / n).max(1e-30)) as f32
}

fn scaled(img: &Image, s: f32) -> Image {
    Image { width: img.width, height: img.height, pixels: img.pixels.iter().map(|p| *p * s).collect() }
}

/// Where the ray through image point `(sx, sy)` in [0, 1]^2 meets the plane `y = 0`.
fn hit_floor(cam: &Camera, sx: f32, sy: f32, aspect: f32) -> Option<Vec3> {
    let d = cam.ray_direction(sx, sy, aspect);
    if d.y >= 0.0 {
        return None;
    }
    let t = -cam.position.y / d.y;
    Some(cam.position + d * t)
}

/// True when the rays through all four corners of pixel `(x, y)` satisfy `inside`.
fn pixel_all(w: u32, h: u32, x: u32, y: u32, inside: &dyn Fn(f32, f32) -> bool) -> bool {
    [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
        .iter()
        .all(|&(dx, dy)| inside((x as f32 + dx) / w as f32, (y as f32 + dy) / h as f32))
}

// ---------------------------------------------------------------------------------------------
// 1. Glossy exponents from 1 to 10^6.

#[test]
fn glossy_exponents_from_one_to_a_million_stay_finite_bounded_and_mirror_the_lamp() {
    let e = 10.0f32;
    let (rd, rs) = (0.1f32, 0.5f32);
    let lamp_c = v(0.0, 1.0, -0.6);
    let camera = Camera::look_at(v(0.0, 0.8, 1.6), v(0.0, 0.0, -0.2), Vec3::Y, 0.8);
    // The mirror point of the lamp's centre on the floor y = 0: the segment from the lamp to the
    // camera's mirror image meets the floor there.
    let c_mirror = v(camera.position.x, -camera.position.y, camera.position.z);
    let t = lamp_c.y / (lamp_c.y + camera.position.y);
    let mirror = lamp_c + (c_mirror - lamp_c) * t;
    let size = 64;
    let (mx, my) = common::project(&camera, mirror, size, size);
    let mut over = Vec::new();
    for exponent in [1.0f32, 10.0, 1e3, 1e5, 1e6] {
        let polygons = vec![
            square(Vec3::ZERO, 1.0, 1, true, 0, Rgb::BLACK),
            square(lamp_c, 0.075, 1, false, 1, Rgb::splat(e)),
        ];
        let floor = glossy("floor", rd, rs, exponent);
        let theta_bound = floor.theta_bound;
        let s = scene(polygons, vec![floor, lamp_material()], camera.clone());
        let out = render(&s, &settings(size, Quality::Draft));
        let img = &out.image;
        assert!(all_finite_nonneg(img), "α = {exponent}: a pixel is NaN, infinite or negative");
        // One bounce from a lamp of radiance E: L_r(ω_r) = ∫ fr L_i cos θi dω_i ≤ E (ρd + ρs a(θr))
        // where a is the lobe's directional albedo (fg is symmetric in ω_i, ω_r), at most its max
        // over incidence. 5% for the estimates (band limiting only spreads the lobe).
        let bound = e * (rd + rs * max_glossy_albedo(exponent, theta_bound));
        let mut best = (0.0f32, 0u32, 0u32);
        for y in 0..size {
            for x in 0..size {
                let on_floor = |sx: f32, sy: f32| {
                    hit_floor(&camera, sx, sy, 1.0).is_some_and(|p| p.x.abs() < 1.0 && p.z.abs() < 1.0)
                };
                if !pixel_all(size, size, x, y, &on_floor) {
                    continue;
                }
                let p = img.get(x, y).max_channel();
                if p > best.0 {
                    best = (p, x, y);
                }
            }
        }
        let mean = mean_value(img);
        eprintln!(
            "α = {exponent}: mean {mean:.4}, brightest floor pixel {:.3} at ({},{}), mirror point at \
             ({mx:.1},{my:.1}), bound {bound:.3}, elements {}, triples {}",
            best.0, best.1, best.2, out.stats.elements, out.stats.triples
        );
        assert!(mean <= bound, "α = {exponent}: mean {mean} above bound {bound}");
        if best.0 > 1.05 * bound {
            over.push(format!(
                "α = {exponent}: floor pixel ({},{}) = {} > bound {bound}",
                best.1, best.2, best.0
            ));
        }
        if exponent >= 1e3 {
            // The lamp (0.15 wide) mirrors into a patch about 3 pixels across around the mirror
            // point; the brightest pixel must be inside it: 3 pixels from the centre.
            let d = ((best.1 as f32 + 0.5 - mx).powi(2) + (best.2 as f32 + 0.5 - my).powi(2)).sqrt();
            assert!(
                d <= 3.0,
                "α = {exponent}: highlight at ({},{}) is {d:.1} px from the mirror point",
                best.1,
                best.2
            );
            // And the highlight is a real reflection of the lamp: at least ρs E / 4 (the lamp's
            // mirror image fills the pixel up to the band limiting of the view).
            assert!(best.0 >= 0.25 * rs * e, "α = {exponent}: highlight only {}", best.0);
        }
    }
    assert!(over.is_empty(), "reflected radiance above E (ρd + ρs max albedo): {over:?}");
}

// ---------------------------------------------------------------------------------------------
// 2. Views and lights at 0.5 degrees above grazing.

#[test]
fn views_and_lights_half_a_degree_above_grazing_stay_finite_and_bounded() {
    let e = 5.0f32;
    let g = 0.5f32.to_radians();
    // Camera 3 away from the floor's centre, 0.5° above its plane; a lamp 3 away on the other
    // side at 0.5° elevation, facing the floor's centre, i.e. 89.5° from the floor's normal.
    let camera = Camera::look_at(v(0.0, 3.0 * g.tan(), 3.0), Vec3::ZERO, Vec3::Y, 0.6);
    let lamp_c = v(-3.0 * g.cos(), 3.0 * g.sin() + 0.03, 0.0);
    let lamp_n = (Vec3::ZERO - lamp_c).normalize();
    let t1 = lamp_n.cross(Vec3::Z).normalize();
    let t2 = lamp_n.cross(t1);
    let h = 0.025;
    let mut lamp = [
        lamp_c - t1 * h - t2 * h,
        lamp_c + t1 * h - t2 * h,
        lamp_c + t1 * h + t2 * h,
        lamp_c - t1 * h + t2 * h,
    ];
    if (lamp[1] - lamp[0]).cross(lamp[2] - lamp[0]).dot(lamp_n) < 0.0 {
        lamp.reverse();
    }
    // Also an overhead lamp so that the grazing view sees a lit floor.
    for (name, floor) in [
        ("lambertian", Material::lambertian("floor", Rgb::splat(0.8))),
        ("glossy", glossy("floor", 0.3, 0.5, 100.0)),
    ] {
        let rho_bound = floor.diffuse.r
            + floor.specular.r * max_glossy_albedo(floor.exponent.max(1.0), floor.theta_bound);
        let rho_bound = if floor.is_glossy() { rho_bound } else { floor.diffuse.r };
        for overhead in [false, true] {
            let mut polygons =
                vec![square(Vec3::ZERO, 1.0, 1, true, 0, Rgb::BLACK), common::quad(lamp, 1, Rgb::splat(e))];
            if overhead {
                polygons.push(square(v(0.0, 1.5, 0.0), 0.2, 1, false, 1, Rgb::splat(e)));
            }
            let s = scene(polygons, vec![floor.clone(), lamp_material()], camera.clone());
            let out = render(&s, &settings(48, Quality::Normal));
            let img = &out.image;
            assert!(all_finite_nonneg(img), "{name}/{overhead}: NaN, infinite or negative pixel");
            // Nothing in view is an emitter (the lamps are outside the frame), so every pixel is
            // reflected light: at most E (ρd + ρs max albedo), 5% for the estimates.
            let m = max_value(img);
            eprintln!("grazing {name}, overhead {overhead}: max {m:.4}, mean {:.5}", mean_value(img));
            assert!(m <= 1.05 * e * rho_bound, "{name}/{overhead}: pixel {m} above {}", e * rho_bound);
            if overhead {
                assert!(m > 0.0, "{name}: the lit floor is seen at grazing");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 3. Patches sharing an edge and touching at a corner.

#[test]
fn patches_sharing_an_edge_or_a_corner_receive_at_most_emission_times_reflectance() {
    let (e, rho) = (2.0f32, 0.6f32);
    // Receiver: the floor [0,1]^2 in x, z at y = 0. Emitter: the wall z = 0 facing +z, either
    // over x in [0, 1] (sharing the floor's edge z = 0) or over x in [-1, 0] (touching it at the
    // corner (0, 0, 0) only).
    let floor = common::quad([v(0., 0., 0.), v(0., 0., 1.), v(1., 0., 1.), v(1., 0., 0.)], 0, Rgb::BLACK);
    let camera = Camera::look_at(v(0.4, 1.3, 2.0), v(0.3, 0.0, 0.3), Vec3::Y, 0.9);
    let size = 48;
    for (name, x0) in [("edge", 0.0f32), ("corner", -1.0)] {
        let wall = common::quad(
            [v(x0, 0., 0.), v(x0 + 1., 0., 0.), v(x0 + 1., 1., 0.), v(x0, 1., 0.)],
            1,
            Rgb::splat(e),
        );
        let s = scene(
            vec![floor.clone(), wall],
            vec![Material::lambertian("floor", Rgb::splat(rho)), lamp_material()],
            camera.clone(),
        );
        let out = render(&s, &settings(size, Quality::Normal));
        let img = &out.image;
        assert!(all_finite_nonneg(img), "{name}: NaN, infinite or negative pixel");
        // B = ρ E F with F ≤ 1 at every point: 2% for the estimates. Pixels on the wall are E.
        let (mut worst, mut near_edge) = (0.0f32, 0.0f32);
        for y in 0..size {
            for x in 0..size {
                let on_floor = |sx: f32, sy: f32| {
                    hit_floor(&camera, sx, sy, 1.0)
                        .is_some_and(|p| (0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.z))
                };
                if pixel_all(size, size, x, y, &on_floor) {
                    let p = img.get(x, y).max_channel();
                    worst = worst.max(p);
                    let c = hit_floor(
                        &camera,
                        (x as f32 + 0.5) / size as f32,
                        (y as f32 + 0.5) / size as f32,
                        1.0,
                    );
                    if c.is_some_and(|c| c.z < 0.15 && (0.3..0.7).contains(&c.x)) {
                        near_edge = near_edge.max(p);
                    }
                }
            }
        }
        eprintln!(
            "{name}: brightest floor pixel {worst:.4}, near the shared corner/edge {near_edge:.4}, ρE {}",
            rho * e
        );
        assert!(worst <= 1.02 * rho * e, "{name}: floor pixel {worst} above ρE = {}", rho * e);
        assert!(max_value(img) <= e * 1.0001, "{name}: a pixel above the emitter's radiance");
        if name == "edge" {
            // Next to the shared edge the wall fills nearly half the hemisphere: F → 1/2 there
            // (a quarter at the edge's end); the floor is really lit, not clamped to 0.
            assert!(near_edge >= 0.2 * rho * e, "edge: near-edge radiance {near_edge}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 4. Scale invariance.

#[test]
fn cornell_box_scaled_by_a_thousandth_and_ten_thousand_renders_the_same_image() {
    let base = cornell();
    let st = settings(64, Quality::Draft);
    let one = render(&base, &st);
    let mut bad = Vec::new();
    for k in [1e-3f32, 1e4] {
        let s = common::transform(&base, &|p| p * k, &|d| d);
        let out = render(&s, &st);
        assert!(all_finite(&out.image), "scale {k}: NaN or infinite pixel");
        let pixels = relative_rmse(&out.image, &one.image);
        let blocks = rel_rmse_raw(&out.image.block_means(4), &one.image.block_means(4));
        eprintln!(
            "scale {k}: rel RMSE of 4x4 blocks {blocks:.2e} (of pixels {pixels:.2e}), elements {} vs {}",
            out.stats.elements, one.stats.elements
        );
        // The bound, 1% relative RMSE, on 4x4 blocks: at 1e-3 the rounding of scaled
        // coordinates flips a few pixels on the lamp's edge from one side to the other (one eye
        // sample at draft quality), 1.5% over single pixels; that is where a sample lands, not a
        // radiance that depends on scale, and averaging the edge pixels' coverage removes it.
        if blocks >= 0.01 {
            bad.push((k, blocks, pixels));
        }
    }
    assert!(bad.is_empty(), "(scale, block rel RMSE, pixel rel RMSE) over 1%: {bad:?}");
}

#[test]
fn cornell_box_scaled_by_a_thousandth_and_ten_thousand_is_within_two_percent_at_normal() {
    // The bound on whole images at `normal`, 64x64 and 256x256: the scaled scene is
    // refined, solved and sampled as the unscaled one, so what differs is where rounding moves
    // a sample or a ray (1.5% and 0.3% at 64x64, 1.0% and 0.1% at 256x256).
    let base = cornell();
    let mut worst = Vec::new();
    for size in [64, 256] {
        let st = settings(size, Quality::Normal);
        let one = render(&base, &st);
        for k in [1e-3f32, 1e4] {
            let s = common::transform(&base, &|p| p * k, &|d| d);
            let d = relative_rmse(&render(&s, &st).image, &one.image);
            eprintln!("{size}x{size}, scale {k}: rel RMSE {d:.4}");
            worst.push((size, k, d));
        }
    }
    assert!(worst.iter().all(|w| w.2 < 0.02), "(size, scale, rel RMSE): {worst:?}");
}

/// The pixels within 1.5 pixels of the image of one of `scene`'s emitters' edges (their
/// centres' signed distance to the projected convex outline), for a `size x size` image.
fn emitter_edge_pixels(scene: &Scene, size: u32) -> Vec<usize> {
    let mut out = Vec::new();
    for poly in scene.polygons.iter().filter(|p| !p.emission.is_black()) {
        let mut outline: Vec<(f32, f32)> =
            poly.corners().iter().map(|&c| common::project(&scene.camera, c, size, size)).collect();
        let n = outline.len();
        let twice_area: f32 = (0..n)
            .map(|i| outline[i].0 * outline[(i + 1) % n].1 - outline[(i + 1) % n].0 * outline[i].1)
            .sum();
        if twice_area < 0.0 {
            outline.reverse();
        }
        for y in 0..size {
            for x in 0..size {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let inside = (0..n)
                    .map(|i| {
                        let (a, b) = (outline[i], outline[(i + 1) % n]);
                        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
                        (ex * (py - a.1) - ey * (px - a.0)) / (ex * ex + ey * ey).sqrt()
                    })
                    .fold(f32::INFINITY, f32::min);
                if inside.abs() < 1.5 {
                    out.push((y * size + x) as usize);
                }
            }
        }
    }
    out
}

/// The largest channel difference, after the clamp to 1, over `pixels`.
fn max_difference_over(a: &Image, b: &Image, pixels: &[usize]) -> f32 {
    pixels
        .iter()
        .map(|&i| {
            let d = a.pixels[i].min_scalar(1.0) - b.pixels[i].min_scalar(1.0);
            d.r.abs().max(d.g.abs()).max(d.b.abs())
        })
        .fold(0.0, f32::max)
}

#[test]
fn a_directly_seen_lamps_edge_does_not_depend_on_the_seed_or_the_scale() {
    // The lamp is about fifty times brighter than the ceiling around it, so a pixel on its edge
    // is mostly its coverage: sampled, a hundred jittered rays left that coverage uncertain by
    // a percent or two, 0.24 of display range between seeds 1 and 2. The bound is 0.05;
    // exact coverage leaves the rest of the pixel's samples (the ceiling beside the lamp) and
    // the rounding of scaled coordinates, about 0.01.
    let base = cornell();
    let size = 64;
    let st = settings(size, Quality::Normal);
    let one = render(&base, &st);
    let edge = emitter_edge_pixels(&base, size);
    assert!(edge.len() > 20, "the lamp's edge crosses {} pixels", edge.len());
    let mut other = st.clone();
    other.params.seed = 2;
    let mut worst = vec![("seed 2", max_difference_over(&render(&base, &other).image, &one.image, &edge))];
    for (k, name) in [(1e-3f32, "scale 1e-3"), (1e4, "scale 1e4")] {
        let s = common::transform(&base, &|p| p * k, &|d| d);
        worst.push((name, max_difference_over(&render(&s, &st).image, &one.image, &edge)));
    }
    eprintln!("largest difference on the lamp's {} edge pixels: {worst:?}", edge.len());
    assert!(worst.iter().all(|w| w.1 <= 0.05), "over 0.05 on the lamp's edge: {worst:?}");
}

/// The relative RMSE between the Cornell box's `normal` images at `size` for seeds 1 and 2.
fn seed_difference(size: u32) -> f32 {
    let base = cornell();
    let st = settings(size, Quality::Normal);
    let one = render(&base, &st);
    let mut other = st.clone();
    other.params.seed = 2;
    relative_rmse(&render(&base, &other).image, &one.image)
}

#[test]
fn two_seeds_of_the_cornell_box_agree_within_two_percent_at_256() {
    // The bound on the whole image. Four shadow rays a pixel toward the lamp at
    // `normal` swung a half-lit pixel by a quarter (2.7% over the image); where they disagree
    // the pixel takes about 64. The rest was pixels straddling two elements, weighed by how
    // many of four samples fell on each side, and the solver's own visibility estimates.
    let d = seed_difference(256);
    eprintln!("seeds 1 and 2 at 256x256: rel RMSE {d:.4}");
    assert!(d < 0.02, "seeds 1 and 2 differ by {d}");
}

#[test]
fn two_seeds_of_the_cornell_box_agree_within_two_percent_at_64() {
    // The bound. At 64x64 a fifth of the pixels straddle a silhouette or a step between
    // elements, and they held 72% of the squared difference between seeds: their 36 samples
    // weighed each surface by how many fell on it (2.3% between seeds 1 and 2). A silhouette's
    // surfaces are now weighed by the share 16x16 eye rays find each covers (1.4%).
    let d = seed_difference(64);
    eprintln!("seeds 1 and 2 at 64x64: rel RMSE {d:.4}");
    assert!(d < 0.02, "seeds 1 and 2 differ by {d}");
}

// ---------------------------------------------------------------------------------------------
// 5. Reflectance near 1 in a closed box.

#[test]
fn closed_box_with_reflectance_near_one_stays_bounded_and_stops() {
    let e = 1.0f32;
    let n = 200u32;
    for rho in [0.99f32, 0.999] {
        let s = common::furnace(e, rho);
        let mut st = settings(32, Quality::Draft);
        st.params.max_iterations = n;
        let out = render(&s, &st);
        let img = &out.image;
        let exact = e / (1.0 - rho);
        let max = max_value(img);
        let mean = mean_value(img);
        let partial = e * (1.0 - rho.powi(n as i32 + 1)) / (1.0 - rho);
        let (it, res) = (out.stats.iterations, out.stats.residual);
        eprintln!(
            "ρ = {rho}: iterations {it}, residual {res:.2e}, mean {mean:.3}, max {max:.3}, \
             E/(1-ρ) {exact:.1}, partial sum to {n} {partial:.3}"
        );
        assert!(all_finite_nonneg(img), "ρ = {rho}: NaN or infinite pixel");
        assert!(max <= 1.005 * exact, "ρ = {rho}: pixel {max} above E/(1-ρ) = {exact}");
        assert!(res.is_finite() && res >= 0.0, "ρ = {rho}: residual {res}");
        assert!(it >= 1 && it <= n, "ρ = {rho}: {it} iterations");
        if it == n {
            // Not converged: the residual says so, and the image is where the iteration is.
            // Jacobi from B = E in a closed uniform box: B_N = E Σ_{k ≤ N} ρ^k (an accelerated
            // iteration can only be closer to E/(1-ρ)). 3% for the form-factor estimates, whose
            // row sums enter as ρ^N.
            assert!(res >= st.params.tolerance, "ρ = {rho}: stopped at the limit with residual {res}");
            assert!(
                mean >= 0.97 * partial && mean <= 1.005 * exact,
                "ρ = {rho}: mean {mean}, partial {partial}"
            );
        } else {
            assert!(res < st.params.tolerance, "ρ = {rho}: stopped early with residual {res}");
            assert!((mean - exact).abs() <= 0.03 * exact, "ρ = {rho}: converged mean {mean} vs {exact}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 6. Emission from 10^-6 to 10^6.

#[test]
fn emission_from_a_millionth_to_a_million_scales_the_image_linearly() {
    let base = cornell();
    let st = settings(48, Quality::Draft);
    let one = render(&base, &st);
    for k in [1e-6f32, 1e-3, 1e3, 1e6] {
        let mut s = base.clone();
        for p in &mut s.polygons {
            p.emission *= k;
        }
        let out = render(&s, &st);
        assert!(all_finite(&out.image), "emission ×{k}: NaN or infinite pixel");
        let err = rel_rmse_raw(&scaled(&out.image, 1.0 / k), &one.image);
        eprintln!(
            "emission ×{k}: rel RMSE of image/k {err:.2e}, elements {}, triples {}",
            out.stats.elements, out.stats.triples
        );
        // Radiance weighting of the refinement is relative, so the mesh is the same; the image
        // is then linear up to float rounding: 1e-3.
        assert!(err < 1e-3, "emission ×{k}: rel RMSE {err}");
        assert_eq!(
            (out.stats.elements, out.stats.triples),
            (one.stats.elements, one.stats.triples),
            "emission ×{k}: the refinement changed"
        );
    }
}

#[test]
fn a_light_past_what_a_float_holds_fails_with_a_clear_error() {
    // A finite sky of 10^38 gathered to irradiance past f32::MAX: the render came out `done`
    // with infinite pixels and no residual (JSON null, against the statistics schema). Near
    // f32::MAX a render either fails saying so or is finite throughout; past it (3 x 10^38
    // over the hemisphere is π times that) it must fail.
    for (sky, must_fail) in [(1e38f32, false), (3e38, true)] {
        let mut st = settings(16, Quality::Draft);
        st.sky = Some(trirad::scene::Sky::Uniform(Rgb::splat(sky)));
        match render_scene(&cornell(), &st, &Silent) {
            Err(RenderError::Solve(SolveError::Overflow)) => {}
            Err(e) => panic!("sky {sky}: another error: {e}"),
            Ok(out) => {
                assert!(!must_fail, "sky {sky}: rendered, residual {}", out.stats.residual);
                assert!(out.stats.residual.is_finite(), "sky {sky}: residual {}", out.stats.residual);
                let bad = out
                    .image
                    .pixels
                    .iter()
                    .filter(|p| !(p.r.is_finite() && p.g.is_finite() && p.b.is_finite()))
                    .count();
                assert_eq!(bad, 0, "sky {sky}: {bad} pixels not finite");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 7. Aeps at the smallest accepted value, and the limits.

fn facing_pair() -> Scene {
    let polygons = vec![
        square(Vec3::ZERO, 0.5, 1, true, 0, Rgb::BLACK),
        square(v(0.0, 1.0, 0.0), 0.5, 1, false, 1, Rgb::splat(1.0)),
    ];
    let camera = Camera::look_at(v(0.0, 0.5, 2.0), v(0.0, 0.3, 0.0), Vec3::Y, 1.0);
    scene(polygons, vec![glossy("floor", 0.5, 0.3, 50.0), lamp_material()], camera)
}

/// [`facing_pair`] with a Lambertian wall beside the floor, clear of it: the lamp's light reaches
/// the floor by sampling, the light between floor and wall through links that refine both.
fn facing_pair_with_wall() -> Scene {
    let mut s = facing_pair();
    s.materials.push(Material::lambertian("wall", Rgb::splat(0.7)));
    s.polygons.push(square(v(-1.0, 0.6, 0.0), 0.5, 0, true, 2, Rgb::BLACK));
    s
}

#[test]
fn smallest_aeps_refines_boundedly_or_stops_at_the_limit_with_a_clear_error() {
    let s = facing_pair();
    let tiny = SolverParams { aeps: 1e-12, ..Quality::Draft.params() };
    assert!(tiny.validate().is_ok(), "1e-12 is the smallest accepted Aeps");
    assert!(SolverParams { aeps: 1e-13, ..tiny.clone() }.validate().is_err(), "below 1e-12 is refused");
    // Loose feps/seps: refinement stops on the error bounds, not on Aeps.
    let loose = RenderSettings {
        width: 32,
        height: 32,
        params: SolverParams { feps: 0.5, seps: 0.5, ..tiny.clone() },
        ..RenderSettings::default()
    };
    let out = render(&s, &loose);
    eprintln!("aeps 1e-12, loose: elements {}, triples {}", out.stats.elements, out.stats.triples);
    assert!(all_finite_nonneg(&out.image));
    assert!(out.stats.elements < 100_000, "bounded refinement: {} elements", out.stats.elements);
    // Tight bounds with low limits: the limit error, naming the limit, not a hang.
    let walled = facing_pair_with_wall();
    for (what, max_elements, max_triples) in
        [("elements", 64usize, 20_000_000usize), ("triples", 2_000_000, 64)]
    {
        let st = RenderSettings {
            width: 32,
            height: 32,
            params: SolverParams { feps: 1e-6, seps: 1e-6, max_elements, max_triples, ..tiny.clone() },
            ..RenderSettings::default()
        };
        let t0 = std::time::Instant::now();
        match render_scene(&walled, &st, &Silent) {
            Err(RenderError::Solve(err @ SolveError::Limit { what: w, limit })) => {
                let msg = err.to_string();
                eprintln!("limit {what}: {msg} after {:.2} s", t0.elapsed().as_secs_f64());
                assert_eq!(w, what);
                assert_eq!(limit, if what == "elements" { max_elements } else { max_triples });
                assert!(msg.contains(what) && msg.contains(&limit.to_string()), "message: {msg}");
            }
            Ok(out) => panic!(
                "{what}: expected the limit error, got {} elements {} triples",
                out.stats.elements, out.stats.triples
            ),
            Err(other) => panic!("{what}: expected the limit error, got {other}"),
        }
        assert!(t0.elapsed().as_secs_f64() < 10.0, "{what}: the limit stops refinement promptly");
    }
}

// ---------------------------------------------------------------------------------------------
// 8. One triangle.

#[test]
fn one_triangle_alone_emitting_or_reflecting() {
    let tri = [v(-0.6, -0.5, 0.0), v(0.7, -0.4, 0.0), v(0.0, 0.6, 0.0)];
    let camera = Camera::look_at(v(0.1, 0.0, 2.0), Vec3::ZERO, Vec3::Y, 0.9);
    let size = 48;
    let inside = |sx: f32, sy: f32| {
        let d = camera.ray_direction(sx, sy, 1.0);
        let p = camera.position + d * (-camera.position.z / d.z);
        (0..3).all(|i| {
            let (a, b) = (tri[i], tri[(i + 1) % 3]);
            (b - a).cross(p - a).z > 0.0
        })
    };
    for (name, e, mat) in
        [("emitting", 3.0f32, lamp_material()), ("reflecting", 0.0, glossy("tri", 0.5, 0.4, 100.0))]
    {
        let poly = Polygon::new(&tri, MaterialId(0), Rgb::splat(e), String::new()).expect("triangle");
        let s = scene(vec![poly], vec![mat], camera.clone());
        let out = render(&s, &settings(size, Quality::Normal));
        let img = &out.image;
        assert!(all_finite_nonneg(img));
        let (mut n_in, mut n_out) = (0, 0);
        for y in 0..size {
            for x in 0..size {
                let p = img.get(x, y);
                if pixel_all(size, size, x, y, &inside) {
                    n_in += 1;
                    // A seen emitter is its emission exactly (nothing reflects back onto it).
                    assert!((p.max_channel() - e).abs() <= 1e-5 * e.max(1.0), "{name}: inside pixel {p:?}");
                } else if pixel_all(size, size, x, y, &|sx, sy| !inside(sx, sy)) {
                    n_out += 1;
                    assert!(p.is_black(), "{name}: background pixel ({x},{y}) {p:?}");
                }
                assert!(p.max_channel() <= e * 1.00001, "{name}: pixel {p:?} above the emission");
            }
        }
        eprintln!("one {name} triangle: {n_in} inside and {n_out} background pixels checked");
        assert!(n_in > 100 && n_out > 100, "{name}: the triangle is in view");
        if e == 0.0 {
            assert!(out.stats.warnings.iter().any(|w| w.contains("no emitter")), "{:?}", out.stats.warnings);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 9. No emitter.

#[test]
fn no_emitter_gives_a_black_image_and_a_warning() {
    let mut s = cornell();
    for p in &mut s.polygons {
        p.emission = Rgb::BLACK;
    }
    let out = render(&s, &settings(32, Quality::Draft));
    assert!(out.image.pixels.iter().all(|p| p.is_black()), "the image is black");
    assert!(
        out.stats.warnings.iter().any(|w| w.contains("no emitter")),
        "warnings: {:?}",
        out.stats.warnings
    );
}

// ---------------------------------------------------------------------------------------------
// 10. An emitter that sees nothing.

#[test]
fn an_emitter_facing_the_open_sky_lights_nothing() {
    let e = 4.0f32;
    // A floor and a wall, and above them a lamp facing up (+y): everything is behind its plane.
    let polygons = vec![
        square(Vec3::ZERO, 1.0, 1, true, 0, Rgb::BLACK),
        square(v(0.0, 0.5, -1.0), 0.5, 2, true, 1, Rgb::BLACK),
        square(v(0.0, 1.2, 0.0), 0.3, 1, true, 2, Rgb::splat(e)),
    ];
    let camera = Camera::look_at(v(0.3, 3.0, 2.0), v(0.0, 0.2, 0.0), Vec3::Y, 0.9);
    let materials = vec![
        Material::lambertian("floor", Rgb::splat(0.8)),
        glossy("wall", 0.2, 0.6, 200.0),
        lamp_material(),
    ];
    let s = scene(polygons, materials, camera.clone());
    let size = 48;
    let out = render(&s, &settings(size, Quality::Normal));
    let img = &out.image;
    assert!(all_finite_nonneg(img));
    let on_lamp = |sx: f32, sy: f32| {
        let d = camera.ray_direction(sx, sy, 1.0);
        let p = camera.position + d * ((1.2 - camera.position.y) / d.y);
        p.x.abs() < 0.3 && p.z.abs() < 0.3
    };
    let (mut n_lamp, mut lit) = (0, 0);
    for y in 0..size {
        for x in 0..size {
            let p = img.get(x, y).max_channel();
            if pixel_all(size, size, x, y, &on_lamp) {
                n_lamp += 1;
                assert!((p - e).abs() <= 1e-5 * e, "lamp pixel {p}");
            } else if pixel_all(size, size, x, y, &|sx, sy| !on_lamp(sx, sy)) && p > 0.0 {
                lit += 1;
            }
        }
    }
    eprintln!("sky-facing emitter: {n_lamp} lamp pixels, {lit} lit receiver pixels");
    assert!(n_lamp > 20, "the lamp is in view");
    assert_eq!(lit, 0, "receivers behind the emitter's plane are black");
}

// ---------------------------------------------------------------------------------------------
// 11. Determinism.

#[test]
fn same_seed_is_bit_identical_and_another_seed_is_close() {
    let s = cornell();
    let st = settings(48, Quality::Normal);
    let a = render(&s, &st);
    let b = render(&s, &st);
    assert_eq!(a.image, b.image, "same input and seed: bit-identical");
    let mut other = st.clone();
    other.params.seed = 12345;
    let c = render(&s, &other);
    assert!(c.image != a.image, "the seed drives the jittered samples");
    // At 48x48 with 2x2 jittered eye samples a pixel straddling an edge swings between the two
    // sides with the seed, so compare 4x4 blocks (clamped to 1 like `relative_rmse`) and means.
    let d = rel_rmse_raw(&c.image.block_means(4), &a.image.block_means(4));
    // Means of the clamped images (the project's measure): unclamped, the few pixels on the
    // lamp's edge, at radiance 51, swing the mean with the seed's coverage of them.
    let clamped_mean = |img: &Image| img.pixels.iter().map(|p| p.min_scalar(1.0).mean()).sum::<f32>();
    let ratio = clamped_mean(&c.image) / clamped_mean(&a.image);
    eprintln!(
        "seed 1 vs 12345: 4x4-block rel RMSE {d:.2e}, mean ratio {ratio:.4}, pixel rel RMSE {:.2e}",
        relative_rmse(&c.image, &a.image)
    );
    // Measured about 5% and 2% (visibility and shadow-ray jitter at normal quality): bounds 8%, 3%.
    assert!(d < 0.08, "another seed: block rel RMSE {d}");
    assert!((ratio - 1.0).abs() < 0.03, "another seed: mean ratio {ratio}");
}

/// Read before the image raises undershoot to zero: each pixel's summed terms are finite and
/// negative by at most a rounding's worth of the image's mean (the per-point corrections of an
/// element's radiance subtract what the element's mean holds).
#[test]
fn cornell_box_pixel_sums_are_never_negative_before_the_clamp() {
    use trirad::render::{render_transport, View};
    let scene = cornell();
    let tracer = trirad::geometry::Tracer::new(&scene);
    let params = Quality::Draft.params();
    let (h, _) = trirad::solver::solve(&scene, &tracer, &params, &Silent).expect("solve");
    let view = View::build(&scene, &tracer, &h, &scene.camera, &params, &Silent).expect("view");
    let transport = render_transport(&scene, &tracer, &h, &view, (64, 64), &params, &Silent).expect("terms");
    let sums = transport.pixel_sums(&h);
    let mean = sums.iter().map(|p| p.mean()).sum::<f32>() / sums.len() as f32;
    // `>=` is false for a NaN: a pixel that is not a number fails too.
    let floor = -1e-4 * mean;
    let bad: Vec<&Rgb> = sums.iter().filter(|p| !(p.r >= floor && p.g >= floor && p.b >= floor)).collect();
    assert!(bad.is_empty(), "{} pixel sums under {floor} or not a number, e.g. {:?}", bad.len(), bad.first());
    let lowest = sums.iter().map(|p| p.min_channel()).fold(f32::INFINITY, f32::min);
    eprintln!("lowest pixel sum {lowest:e}, mean {mean}");
}

// ---------------------------------------------------------------------------------------------
// Randomized small scenes from a seeded loop, so a failure names the seed that made it.

fn random_scene(rng: &mut Rng) -> Scene {
    let mut u = |lo: f32, hi: f32| lo + (hi - lo) * rng.next_f32();
    let mut materials = Vec::new();
    let mut mat = |u: &mut dyn FnMut(f32, f32) -> f32| {
        let d = u(0.0, 0.7);
        let m = if u(0.0, 1.0) < 0.5 {
            Material::lambertian("m", Rgb::new(d, u(0.0, 0.7), u(0.0, 0.7)))
        } else {
            let exponent = 10f32.powf(u(0.0, 4.0));
            let mut m = glossy("m", d * 0.5, u(0.1, 0.5), exponent);
            // The importer's energy rule: ρd + ρs · max albedo ≤ 1.
            let a = max_glossy_albedo(exponent, m.theta_bound);
            let total = m.diffuse.r + m.specular.r * a;
            if total > 1.0 {
                m.specular *= (1.0 - m.diffuse.r) / a;
            }
            m
        };
        materials.push(m);
        materials.len() as u32 - 1
    };
    let walls = mat(&mut u);
    let mut polygons = common::box_faces(Vec3::splat(-1.0), Vec3::splat(1.0), walls, Rgb::BLACK);
    let lamp_e = Rgb::new(u(0.1, 20.0), u(0.1, 20.0), u(0.1, 20.0));
    let lamp_m = mat(&mut u);
    polygons.push(square(v(u(-0.5, 0.5), 0.99, u(-0.5, 0.5)), u(0.1, 0.4), 1, false, lamp_m, lamp_e));
    let n = 1 + (u(0.0, 3.0) as usize);
    for _ in 0..n {
        let c = v(u(-0.6, 0.6), u(-0.8, 0.6), u(-0.6, 0.6));
        let a = v(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)).normalize_or(Vec3::X) * u(0.1, 0.4);
        let b = a.cross(v(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0))).normalize_or(Vec3::Y) * u(0.1, 0.4);
        let m = mat(&mut u);
        let emission = if u(0.0, 1.0) < 0.2 { Rgb::splat(u(0.0, 5.0)) } else { Rgb::BLACK };
        if let Some(p) = Polygon::new(
            &[c - a - b, c + a - b, c + a + b, c - a + b],
            MaterialId(m),
            emission,
            String::new(),
        ) {
            polygons.push(p);
        }
    }
    let camera = Camera::look_at(
        v(u(-0.3, 0.3), u(-0.3, 0.3), 0.95),
        v(u(-0.3, 0.3), u(-0.5, 0.0), -1.0),
        Vec3::Y,
        1.1,
    );
    scene(polygons, materials, camera)
}

/// A random rotation by multiples of 90° (a signed axis permutation of determinant +1): exact in
/// floating point and it keeps the bounding box's diagonal, which `aeps` is relative to.
fn random_right_angle_rotation(rng: &mut Rng) -> impl Fn(Vec3) -> Vec3 {
    let perms = [[0usize, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]];
    let k = (rng.next_u32() % 6) as usize;
    let perm = perms[k];
    let mut sign = [1.0f32; 3];
    for s in sign.iter_mut().take(2) {
        if rng.next_u32() % 2 == 1 {
            *s = -1.0;
        }
    }
    // Odd permutations (the last three) flip orientation: compensate with the third sign.
    let parity = if k >= 3 { -1.0 } else { 1.0 };
    sign[2] = parity * sign[0] * sign[1];
    move |p: Vec3| {
        let a = p.to_array();
        Vec3::new(sign[0] * a[perm[0]], sign[1] * a[perm[1]], sign[2] * a[perm[2]])
    }
}

/// Pixels of a 32x32 image that may change under a rigid motion because a sample crossed an edge.
const FLIPS: usize = 2;

/// Relative RMSE between `a` and `b` over all pixels but those that differ by more than 1% of
/// the mean (a sample that crossed an edge), and how many those are.
fn rel_rmse_but_flips(a: &Image, b: &Image) -> (f32, usize) {
    let mean = mean_value(b).max(1e-30);
    let d: Vec<f32> = a.pixels.iter().zip(&b.pixels).map(|(p, q)| (p.mean() - q.mean()).abs()).collect();
    let kept: Vec<f32> = d.iter().copied().filter(|&x| x <= 0.01 * mean).collect();
    let rmse = (kept.iter().map(|x| f64::from(x * x)).sum::<f64>() / kept.len().max(1) as f64).sqrt();
    (rmse as f32 / mean, d.len() - kept.len())
}

#[test]
fn random_small_scenes_are_finite_and_invariant_under_rigid_motion() {
    let mut rng = Rng::new(20_240_501);
    let mut st = settings(32, Quality::Draft);
    // Coarser refinement than draft keeps 40 solves within a few seconds. One refinement pass:
    // the second is weighed by the first solution, whose rounding under the motion can flip a
    // link's split and change a region by more than rounding; this test holds the pipeline to
    // rounding, and tests/properties.rs holds the two passes to block means.
    st.params = SolverParams { feps: 0.2, seps: 0.2, aeps: 1e-2, refine_passes: 1, ..st.params };
    let mut worst = (0.0f32, 0);
    for case in 0..20 {
        let s = random_scene(&mut rng);
        let out = render(&s, &st);
        assert!(all_finite(&out.image), "case {case}: NaN or infinite pixel");
        let r = random_right_angle_rotation(&mut rng);
        let t = v(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 10.0 - 5.0;
        let moved = common::transform(&s, &|p| r(p) + t, &r);
        let out2 = render(&moved, &st);
        assert!(all_finite(&out2.image), "case {case} moved: NaN or infinite pixel");
        // An eye sample that lands within rounding of an edge between surfaces can cross it
        // under the motion, and a pixel centre that does changes its edge sampling (1 sample
        // against 16 at draft): one such pixel of 1,024 put a whole image 4e-3 apart. Those
        // pixels are counted (at most `FLIPS`), and the rest must agree to rounding.
        let (d, flips) = rel_rmse_but_flips(&out2.image, &out.image);
        eprintln!(
            "case {case}: {} polygons, rel RMSE under motion {d:.2e} besides {flips} flipped pixels, \
             elements {} vs {}, mean {:.4}",
            s.polygons.len(),
            out.stats.elements,
            out2.stats.elements,
            mean_value(&out.image)
        );
        assert!(flips <= FLIPS, "case {case}: {flips} pixels changed by more than rounding");
        if d > worst.0 {
            worst = (d, case);
        }
    }
    // Refinement and sampling depend only on relative geometry and on patch identities, so a
    // rigid motion changes the image by float rounding only (but for the flipped pixels): 1e-3.
    assert!(worst.0 < 1e-3, "worst rel RMSE under rigid motion {} (case {})", worst.0, worst.1);
}

// Arbitrary rotations combined with uniform scaling: tests/properties.rs (proptest).
