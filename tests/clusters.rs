//! Clustering against independent truths: a clustered furnace renders its closed
//! form, a scene without an emitter gets no links however large, a clustered hierarchy re-lit
//! equals a fresh solve, the output does not depend on the thread count, links grow no faster
//! than the polygons, and a clustered room agrees with the path tracer.

use trirad::bench::scale::scale_scene;
use trirad::geometry::Tracer;
use trirad::pipeline::{relight, render_scene, solve_scene, view_scene_keeping, RenderSettings};
use trirad::reference::{render_reference, ReferenceParams};
use trirad::render::{relative_rmse, Image};
use trirad::scene::Scene;
use trirad::solver::{Quality, Silent};
use trirad::Rgb;

fn settings(size: u32, quality: Quality) -> RenderSettings {
    RenderSettings { width: size, height: size, params: quality.params(), ..RenderSettings::default() }
}

/// The scale room at about `triangles` triangles with every material Lambertian of reflectance
/// `rho` (glossy ones too), and every polygon emitting `e` when given.
fn lambertian_room(triangles: usize, rho: Option<f32>, e: Option<f32>) -> Scene {
    let mut s = scale_scene(triangles);
    for m in &mut s.materials {
        if let Some(rho) = rho {
            m.diffuse = Rgb::splat(rho);
        } else if m.is_glossy() {
            m.diffuse = Rgb::splat(0.6);
        }
        m.specular = Rgb::BLACK;
    }
    if let Some(e) = e {
        for p in &mut s.polygons {
            p.emission = Rgb::splat(e);
        }
    }
    s
}

fn mean(img: &Image) -> f32 {
    img.pixels.iter().map(|p| p.mean()).sum::<f32>() / img.pixels.len() as f32
}

#[test]
fn a_clustered_furnace_renders_emission_over_one_minus_reflectance() {
    // A closed room of 800-odd triangles, past the all-pairs size. Every surface emits 1 and
    // reflects 0.5, so the radiance is 2 everywhere.
    let scene = lambertian_room(1_000, Some(0.5), Some(1.0));
    assert!(scene.polygons.len() > 128, "{} inputs: clustered", scene.polygons.len());
    let furnace = |ray_links: u32| {
        let mut st = settings(48, Quality::Normal);
        st.params.ray_links = ray_links;
        let out = render_scene(&scene, &st, &Silent).expect("furnace");
        let m = mean(&out.image);
        let within = out.image.pixels.iter().filter(|p| (p.mean() - 2.0).abs() < 0.06).count() as f32
            / out.image.pixels.len() as f32;
        eprintln!(
            "clustered furnace, ray links {ray_links}: mean {m:.4}, {:.1}% of pixels within 3%",
            100.0 * within
        );
        (out.stats, m, within)
    };
    // Through cluster links, which conserve the energy they carry (the mean) and share it among
    // members by an approximation the refinement bounds: 90% of pixels within 3% (91.4% with the
    // elements' radiance in the image, 99.5% with the final gather at every pixel).
    let (stats, m, within) = furnace(0);
    assert!(stats.cluster_links > 1_000, "{} cluster links", stats.cluster_links);
    assert!((m - 2.0).abs() < 0.02, "mean radiance {m}, expected 2");
    assert!(within > 0.9, "only {:.1}% of pixels within 3% of 2", 100.0 * within);
    // By the default ray links, which see what lies between members: 97% (98.7%).
    let (stats, m, within) = furnace(Quality::Normal.params().ray_links);
    assert!(stats.ray_links > 10_000 && stats.cluster_links == 0, "{stats:?}");
    assert!((m - 2.0).abs() < 0.02, "mean radiance {m}, expected 2");
    assert!(within > 0.97, "only {:.1}% of pixels within 3% of 2", 100.0 * within);
}

#[test]
fn a_large_scene_without_an_emitter_gets_no_links_and_renders_black() {
    let mut scene = scale_scene(16_000);
    for p in &mut scene.polygons {
        p.emission = Rgb::BLACK;
    }
    let out = render_scene(&scene, &settings(32, Quality::Normal), &Silent).expect("unlit");
    assert_eq!(out.stats.triples, 0, "no light to carry, no links");
    assert!(out.image.pixels.iter().all(|p| p.is_black()));
    assert!(out.stats.warnings.iter().any(|w| w.contains("no emitter")), "{:?}", out.stats.warnings);
}

#[test]
fn a_clustered_hierarchy_relit_equals_a_fresh_solve_with_the_new_light() {
    let scene = scale_scene(1_000);
    assert!(scene.polygons.len() > 128);
    let tracer = Tracer::new(&scene);
    let st = settings(48, Quality::Draft);
    let solved = solve_scene(&scene, &tracer, &st.params, &Silent).expect("solve");
    assert!(!solved.hierarchy.ray_links.hits.is_empty() && !solved.hierarchy.ctlinks.is_empty());
    let (first, kept) = view_scene_keeping(&scene, &tracer, &solved, &st, &Silent).expect("view");
    let lights = [("lamp".to_string(), Rgb::new(3.0, 6.0, 9.0))].into_iter().collect();
    let mut relit_scene = scene.clone();
    assert!(relit_scene.override_lights(&lights).is_empty(), "the lamp is named lamp");
    let relit = relight(&relit_scene, &solved, &st.params, &Silent).expect("relight");
    let fast = kept.relit(&relit);
    let fresh = render_scene(&relit_scene, &RenderSettings { lights, ..st.clone() }, &Silent).expect("fresh");
    let d = relative_rmse(&fast.image, &fresh.image);
    eprintln!("relit clustered view vs fresh render: {d:.2e}");
    // Refinement sees emitters at unit radiance, so both solve over the same links and clusters;
    // only the choice of links re-evaluated per pixel may differ, as for patches: 1%.
    assert!(d < 0.01, "relit kept view vs fresh render: {d}");
    assert!(relative_rmse(&fast.image, &first.image) > 0.05, "the new light shows");
}

#[test]
fn a_clustered_render_is_the_same_on_one_thread_and_two() {
    let scene = scale_scene(1_000);
    let st = settings(32, Quality::Draft);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| render_scene(&scene, &st, &Silent).expect("render"))
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.stats.triples, two.stats.triples);
    assert!(one.image.pixels == two.image.pixels, "the image depends on the thread count");
}

#[test]
fn lambertian_links_grow_slower_than_the_polygons() {
    // Four times the polygons (the same room, finer tessellation) at fixed bounds: the links of
    // an Aeps-bounded hierarchy grow with the scene's area over Aeps, not with its polygons.
    let links = |n: usize| {
        let out = render_scene(&lambertian_room(n, None, None), &settings(16, Quality::Draft), &Silent)
            .expect("render");
        (out.stats.input_patches, out.stats.links_by_kind.lambertian)
    };
    let ((k1, l1), (k4, l4)) = (links(4_000), links(16_000));
    let growth = (l4 as f64 / l1 as f64).ln() / (k4 as f64 / k1 as f64).ln();
    eprintln!("inputs {k1} -> {k4}, links {l1} -> {l4}: log-log slope {growth:.2}");
    assert!(growth < 1.0, "links grew with slope {growth:.2} against the inputs");
}

#[test]
fn a_clustered_room_agrees_with_the_path_tracer() {
    let scene = lambertian_room(4_000, None, None);
    let st = settings(64, Quality::Normal);
    let ours = render_scene(&scene, &st, &Silent).expect("render");
    let tracer = Tracer::new(&scene);
    let params = ReferenceParams { width: 64, height: 64, spp: 256, seed: 7, max_depth: 64 };
    let reference = render_reference(&scene, &tracer, &params, &|| false).expect("reference");
    let d = relative_rmse(&ours.image, &reference);
    let ratio = mean(&ours.image) / mean(&reference);
    eprintln!("clustered room at normal vs 256 spp: rel RMSE {d:.3}, mean ratio {ratio:.3}");
    // 0.048 and 0.988 measured, the 256-spp reference's own noise included (0.072 and 0.975
    // through the cluster links alone).
    assert!(d < 0.065, "relative RMSE {d}");
    assert!((ratio - 1.0).abs() < 0.03, "mean ratio {ratio}");
}

/// Thirty thin parallel fins on a floor under a square lamp, white (0.85), every fin face one
/// polygon much larger than the gaps between fins: light bounces many times in the grooves,
/// and a face's one element value is seen from a fin's width away.
fn finned_block() -> Scene {
    use glam::Vec3;
    use trirad::scene::{Camera, Material, MaterialId, Polygon};
    let v = Vec3::new;
    let mut polygons = Vec::new();
    let mut quad = |c: [Vec3; 4], material: u32, emission: f32, name: &str| {
        let p = Polygon::new(&c, MaterialId(material), Rgb::splat(emission), name.to_string()).expect("quad");
        polygons.push(p);
    };
    quad([v(-4.0, 0.0, -4.0), v(-4.0, 0.0, 12.0), v(4.0, 0.0, 12.0), v(4.0, 0.0, -4.0)], 1, 0.0, "floor");
    let (len, height, thick, pitch) = (3.0, 1.0, 0.04, 0.25);
    for k in 0..30 {
        let (z0, z1) = (k as f32 * pitch, k as f32 * pitch + thick);
        let name = format!("fin-{k}");
        let (x0, x1) = (-len / 2.0, len / 2.0);
        quad([v(x0, 0.0, z0), v(x0, height, z0), v(x1, height, z0), v(x1, 0.0, z0)], 0, 0.0, &name);
        quad([v(x1, 0.0, z1), v(x1, height, z1), v(x0, height, z1), v(x0, 0.0, z1)], 0, 0.0, &name);
        quad([v(x0, height, z0), v(x0, height, z1), v(x1, height, z1), v(x1, height, z0)], 0, 0.0, &name);
        quad([v(x0, 0.0, z1), v(x0, height, z1), v(x0, height, z0), v(x0, 0.0, z0)], 0, 0.0, &name);
        quad([v(x1, 0.0, z0), v(x1, height, z0), v(x1, height, z1), v(x1, 0.0, z1)], 0, 0.0, &name);
    }
    let (c, h) = (v(0.5, 3.0, 3.5), 0.5);
    quad([c + v(-h, 0.0, -h), c + v(h, 0.0, -h), c + v(h, 0.0, h), c + v(-h, 0.0, h)], 2, 20.0, "lamp");
    let materials = vec![
        Material::lambertian("fins", Rgb::splat(0.85)),
        Material::lambertian("floor", Rgb::splat(0.6)),
        Material::lambertian("lamp", Rgb::BLACK),
    ];
    let camera = Camera::look_at(v(4.0, 3.2, -2.5), v(0.0, 0.4, 3.0), Vec3::Y, 0.6);
    Scene::new(polygons, materials, camera)
}

#[test]
fn final_gather_rays_that_meet_a_near_face_bounce_on_instead_of_reading_its_element() {
    let scene = finned_block();
    assert!(scene.polygons.len() > 128, "{} inputs: clustered", scene.polygons.len());
    let tracer = Tracer::new(&scene);
    let params = ReferenceParams { width: 48, height: 48, spp: 1024, seed: 7, max_depth: 64 };
    let reference = render_reference(&scene, &tracer, &params, &|| false).expect("reference");
    let render = |bounces: u32| {
        let mut st = settings(48, Quality::Draft);
        st.params.gather_bounces = bounces;
        let out = render_scene(&scene, &st, &Silent).expect("render");
        let (d, ratio) = (relative_rmse(&out.image, &reference), mean(&out.image) / mean(&reference));
        let b = relative_rmse(&out.image.block_means(8), &reference.block_means(8));
        eprintln!(
            "finned block, gather bounces {bounces}: rel RMSE {d:.4}, block 8 {b:.4}, mean ratio {ratio:.4}"
        );
        (d, b, ratio)
    };
    // Measured: 0.143, block 0.062 reading the elements; 0.128, block 0.034 bouncing on (and
    // 0.031 with four bounces): the error that does not average out over blocks is the
    // elements' one value seen from close by.
    let (d0, b0, _) = render(0);
    let (d2, b2, r2) = render(Quality::Draft.params().gather_bounces);
    assert!(b2 < 0.7 * b0 && b2 < 0.045, "block 8 error {b2} bouncing on, {b0} reading the elements");
    assert!(d2 < d0, "rel RMSE {d2} bouncing on, {d0} reading the elements");
    assert!((r2 - 1.0).abs() < 0.02, "mean ratio {r2}");
}

#[test]
fn a_ray_linked_solve_links_only_pairs_that_mesh_a_polygon_larger_than_aeps() {
    // Every receiver gathers by its rays, so a link only meshes: none between two polygons of
    // Aeps or less (the room's columns and spheres are made of them; its walls are larger).
    let scene = lambertian_room(4_000, None, None);
    let tracer = Tracer::new(&scene);
    let params = Quality::Normal.params();
    let solved = solve_scene(&scene, &tracer, &params, &Silent).expect("solve");
    let h = &solved.hierarchy;
    let large = |p: u32| scene.polygons[h.patches[p as usize].geom.key.input as usize].area > h.aeps_abs;
    let small_faces = scene.polygons.iter().filter(|p| p.area <= h.aeps_abs).count();
    assert!(small_faces > 1_000, "{small_faces} polygons of Aeps or less");
    assert!(!h.dlinks.is_empty() && !h.ray_links.hits.is_empty());
    let between_small = h.dlinks.iter().filter(|l| !large(l.src) && !large(l.dst)).count();
    assert_eq!(
        between_small,
        0,
        "{between_small} of {} links join two polygons of Aeps or less",
        h.dlinks.len()
    );
}

#[test]
fn an_element_partly_inside_a_closed_part_is_lit_by_its_open_points() {
    // The clustered furnace (radiance 2 everywhere) with closed boxes sunk through the floor,
    // as parts of a CAD model interpenetrate: the floor's elements under them have points
    // inside, whose rays meet the boxes' backs. An element is seen and sends from its open part
    // only, so every pixel still reads 2.
    use glam::Vec3;
    use trirad::scene::{MaterialId, Polygon};
    let mut scene = lambertian_room(1_000, Some(0.5), Some(1.0));
    let material = scene.polygons[0].material;
    for (k, c) in
        [Vec3::new(2.3, 0.0, 1.7), Vec3::new(4.1, 0.0, 3.6), Vec3::new(1.2, 0.0, 4.4)].into_iter().enumerate()
    {
        let (lo, hi) = (c - Vec3::new(0.6, 0.5, 0.6), c + Vec3::new(0.6, 0.5, 0.6));
        let v = |x: bool, y: bool, z: bool| {
            Vec3::new(if x { hi.x } else { lo.x }, if y { hi.y } else { lo.y }, if z { hi.z } else { lo.z })
        };
        let faces = [
            [v(false, true, false), v(false, true, true), v(true, true, true), v(true, true, false)],
            [v(false, false, false), v(true, false, false), v(true, false, true), v(false, false, true)],
            [v(false, false, false), v(false, false, true), v(false, true, true), v(false, true, false)],
            [v(true, false, false), v(true, true, false), v(true, true, true), v(true, false, true)],
            [v(false, false, false), v(false, true, false), v(true, true, false), v(true, false, false)],
            [v(false, false, true), v(true, false, true), v(true, true, true), v(false, true, true)],
        ];
        for f in faces {
            let p =
                Polygon::new(&f, MaterialId(material.0), Rgb::splat(1.0), format!("box-{k}")).expect("face");
            scene.polygons.push(p);
        }
    }
    let out = render_scene(&scene, &settings(48, Quality::Normal), &Silent).expect("furnace");
    let within = out.image.pixels.iter().filter(|p| (p.mean() - 2.0).abs() < 0.06).count() as f32
        / out.image.pixels.len() as f32;
    let dark = out.image.pixels.iter().filter(|p| p.mean() < 1.97).count();
    let bright = out.image.pixels.iter().filter(|p| p.mean() > 2.03).count();
    eprintln!(
        "furnace with sunk boxes: {:.1}% of pixels within 3% of 2, {dark} under 1.97, {bright} over 2.03",
        100.0 * within
    );
    // Measured: 126 of 2,304 pixels under 1.97 and none over 2.03; 416 under when the rays of
    // the points inside the boxes count as dark.
    assert!(dark < 200 && bright < 20, "{dark} pixels under 1.97, {bright} over 2.03");
    assert!(within > 0.98, "only {:.1}% of pixels within 3% of 2", 100.0 * within);
}
