//! `trirad render` and `trirad reference`: one image of a scene, by the solver or by the path
//! tracer, from the command line's arguments.

use std::path::Path;
use std::time::Instant;

use trirad::pipeline::{render_scene, RenderSettings};
use trirad::scene::Scene;

use super::progress::StderrProgress;
use crate::{load_scene, set_threads, ReferenceArgs, RenderArgs};

/// Each warning once, as a `warning: ` line on stderr, unless `quiet`.
pub fn print_warnings(warnings: &[String], quiet: bool) {
    if quiet {
        return;
    }
    let mut seen = std::collections::HashSet::new();
    for w in warnings.iter().filter(|w| seen.insert(w.as_str())) {
        eprintln!("warning: {w}");
    }
}

/// The warnings a render of `scene` (its light overrides applied, `unmatched` those that named
/// nothing) lists in its statistics, in the same order: a reference warns as a render does.
pub fn scene_warnings(scene: &Scene, unmatched: &[String]) -> Vec<String> {
    let mut warnings = trirad::pipeline::scene_warnings(scene);
    warnings.extend(unmatched.iter().map(|name| trirad::pipeline::unmatched_light(name)));
    warnings
}

/// Fail before the solve, not after it, when an output cannot be written.
pub fn check_outputs(a: &RenderArgs) -> Result<(), String> {
    for out in &a.out {
        let ext = out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if !matches!(ext.as_deref(), Some("png") | Some("exr")) {
            return Err(format!("--out {}: the name must end in .png or .exr", out.display()));
        }
    }
    for path in a.out.iter().chain(&a.mesh).chain(&a.stats) {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if !dir.is_dir() {
            return Err(format!("cannot write {}: no such directory {}", path.display(), dir.display()));
        }
    }
    Ok(())
}

/// The preset of `--quality` with the knobs given on the command line.
pub fn solver_params(a: &RenderArgs) -> trirad::solver::SolverParams {
    // A local render, not a service's: its limits are the machine's unless given.
    let mut params = trirad::solver::SolverParams {
        max_triples: usize::try_from(a.max_triples).unwrap_or(usize::MAX),
        max_memory_mb: a.max_memory_mb.map_or_else(
            || trirad::memory::machine_memory().map_or(4096, |b| b / 1_000_000 * 3 / 4),
            |v| usize::try_from(v).unwrap_or(usize::MAX),
        ),
        ..a.quality.params()
    };
    if let Some(v) = a.feps {
        params.feps = v;
    }
    if let Some(v) = a.seps {
        params.seps = v;
        params.ceps = v;
    }
    if let Some(v) = a.ceps {
        params.ceps = v;
    }
    if let Some(v) = a.aeps {
        params.aeps = v;
    }
    if let Some(v) = a.max_iterations {
        params.max_iterations = v;
    }
    if let Some(v) = a.detail_share {
        params.detail_share = v;
    }
    if let Some(v) = a.final_gather {
        params.final_gather = v;
    }
    if let Some(v) = a.importance {
        params.importance = v;
    }
    if let Some(v) = a.gather_bounces {
        params.gather_bounces = v;
    }
    if let Some(v) = a.ray_links {
        params.ray_links = v;
    }
    if let Some(v) = a.seed {
        params.seed = v;
    }
    params
}

pub fn render(a: RenderArgs) -> Result<(), String> {
    set_threads(a.threads)?;
    check_outputs(&a)?;
    let t0 = Instant::now();
    let scene = load_scene(&a.scene)?;
    let load_s = t0.elapsed().as_secs_f64();
    let settings = RenderSettings {
        width: a.width,
        height: a.height,
        params: solver_params(&a),
        mesh: a.mesh.is_some(),
        ..RenderSettings::default()
    };
    let settings = a.light.apply(settings, &scene)?;
    let progress = StderrProgress::new(a.progress);
    let rendered = render_scene(&scene, &settings, &progress);
    progress.finish(rendered.is_ok());
    let mut out = rendered.map_err(|e| e.to_string())?;
    print_warnings(&out.stats.warnings, a.quiet);
    out.stats.timings_s.load = load_s;
    out.stats.timings_s.total += load_s;
    for path in &a.out {
        out.image.save_exposed(path, settings.exposure).map_err(|e| e.to_string())?;
    }
    if let (Some(path), Some(mesh)) = (&a.mesh, &out.mesh) {
        mesh.save(path).map_err(|e| e.to_string())?;
    }
    if let Some(path) = &a.stats {
        let json = serde_json::to_string_pretty(&out.stats).map_err(|e| e.to_string())?;
        std::fs::write(path, json + "\n").map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

pub fn reference(a: ReferenceArgs) -> Result<(), String> {
    set_threads(a.threads)?;
    if a.spp == 0 || a.spp > 1 << 20 {
        return Err(format!("--spp must be in 1..=1048576, got {}", a.spp));
    }
    if !(1..=8192).contains(&a.width) || !(1..=8192).contains(&a.height) {
        return Err("--width and --height must be in 1..=8192".into());
    }
    let mut scene = load_scene(&a.scene)?;
    let settings = a.light.apply(RenderSettings::default(), &scene)?;
    if let Some(camera) = &settings.camera {
        scene.camera = camera.clone();
    }
    trirad::pipeline::validate(&settings).map_err(|e| e.to_string())?;
    let unmatched = trirad::pipeline::apply_lights(&mut scene, &settings);
    print_warnings(&scene_warnings(&scene, &unmatched), a.quiet);
    let tracer = trirad::geometry::Tracer::new(&scene);
    let params = trirad::reference::ReferenceParams {
        width: a.width,
        height: a.height,
        spp: a.spp,
        seed: a.seed,
        max_depth: a.max_depth,
    };
    let img = trirad::reference::render_reference(&scene, &tracer, &params, &|| false).ok_or("cancelled")?;
    for path in &a.out {
        img.save_exposed(path, settings.exposure).map_err(|e| e.to_string())?;
    }
    Ok(())
}
