//! `trirad bench trade`: the speed/accuracy trade of the hierarchical solver against a converged
//! path-traced reference, and the path tracer's own error against time.
//!
//! For every scene a converged reference is rendered (and cached as
//! `DIR/ref-<scene>-<size>-<spp>.exr`), then Feps = Seps and Aeps are swept (the other knobs of
//! the `normal` preset kept) and the three presets rendered; each render's time, size and error
//! go to `DIR/trade.csv`. The path tracer is timed at a few sample counts with another seed and
//! judged against the same reference (`DIR/pathtracer.csv`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::geometry::Tracer;
use crate::pipeline::{render_scene, RenderSettings};
use crate::reference::{render_reference, ReferenceParams};
use crate::render::{relative_rmse, Image};
use crate::scene::{load_path, load_slice, samples, Scene};
use crate::solver::{Quality, Silent, SolverParams};

/// The columns of `trade.csv`, in order.
pub const TRADE_COLUMNS: &str =
    "scene,quality,feps,seps,aeps,elements,triples,seconds,peak_mb,rel_rmse,mean_ratio";
/// The columns of `pathtracer.csv`, in order.
pub const PATHTRACER_COLUMNS: &str = "scene,spp,seconds,rel_rmse";

/// What to measure.
#[derive(Clone, Debug)]
pub struct TradeConfig {
    /// Sample scene names or glTF paths.
    pub scenes: Vec<String>,
    /// Image width and height.
    pub size: u32,
    /// Samples per pixel of the converged reference.
    pub ref_spp: u32,
    /// Feps = Seps values of the sweep.
    pub feps: Vec<f32>,
    /// Aeps values of the sweep.
    pub aeps: Vec<f32>,
    /// Sample counts at which the path tracer's own error is measured.
    pub pt_spp: Vec<u32>,
    /// Also render the three presets.
    pub presets: bool,
}

/// The default scenes of the sweep.
pub const DEFAULT_SCENES: [&str; 3] = ["cornell", "fig9-alpha100", "cube-slabs"];

/// The glossy suite (`--scenes glossy`, run from the checkout): the rooms of `scenes/glossy/`,
/// where glossy surfaces see each other, with Figure 9 and cube-slabs.
pub const GLOSSY_SUITE: [&str; 7] = [
    "scenes/glossy/cornell-glossy.gltf",
    "scenes/glossy/facing-walls.gltf",
    "scenes/glossy/mirror-floor.gltf",
    "scenes/glossy/mixed-exponents.gltf",
    "scenes/glossy/grazing-block.gltf",
    "fig9-alpha100",
    "cube-slabs",
];

/// The scenes a `--scenes` list names: `glossy` stands for [`GLOSSY_SUITE`].
pub fn expand_scenes(names: &[String]) -> Vec<String> {
    names
        .iter()
        .flat_map(|n| match n.as_str() {
            "glossy" => GLOSSY_SUITE.iter().map(|s| s.to_string()).collect(),
            _ => vec![n.clone()],
        })
        .collect()
}

impl TradeConfig {
    /// The full sweep: 128x128, a 1024 spp reference, 5 x 3 bounds plus the presets.
    pub fn full() -> TradeConfig {
        TradeConfig {
            scenes: DEFAULT_SCENES.iter().map(|s| s.to_string()).collect(),
            size: 128,
            ref_spp: 1024,
            feps: vec![0.1, 0.05, 0.02, 0.01, 0.005],
            aeps: vec![6e-3, 2e-3, 6e-4],
            pt_spp: vec![4, 16, 64, 256],
            presets: true,
        }
    }

    /// A few seconds' sweep for tests: 32x32, a 1024 spp reference (at 64 its noise, 12%, hid
    /// the presets' differences), 2 x 2 bounds plus the presets.
    pub fn quick() -> TradeConfig {
        TradeConfig {
            size: 32,
            feps: vec![0.1, 0.02],
            aeps: vec![3e-3, 1e-3],
            pt_spp: vec![4, 16],
            ..TradeConfig::full()
        }
    }
}

/// One render of the sweep: a row of `trade.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct TradeRow {
    /// Scene name.
    pub scene: String,
    /// `draft`, `normal`, `high`, or `sweep`.
    pub quality: String,
    /// Feps of the render.
    pub feps: f32,
    /// Seps of the render.
    pub seps: f32,
    /// Aeps of the render.
    pub aeps: f32,
    /// Elements (hierarchy and eye refinement).
    pub elements: usize,
    /// Linked triples.
    pub triples: usize,
    /// Total render seconds (load to image).
    pub seconds: f64,
    /// Refine + gather seconds (not in the CSV).
    pub solve_seconds: f64,
    /// Memory of the hierarchy and view in MB.
    pub peak_mb: f64,
    /// Relative RMSE against the converged reference.
    pub rel_rmse: f32,
    /// Mean luminance over the reference's.
    pub mean_ratio: f32,
}

/// One path-traced render at a low sample count: a row of `pathtracer.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct PathTracerRow {
    /// Scene name.
    pub scene: String,
    /// Samples per pixel.
    pub spp: u32,
    /// Seconds of the render (including building the ray caster).
    pub seconds: f64,
    /// Relative RMSE against the converged reference.
    pub rel_rmse: f32,
}

/// A preset against the path tracer given the same time: a row of `equal_time.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct EqualTimeRow {
    /// Scene name.
    pub scene: String,
    /// The preset.
    pub quality: String,
    /// Its render seconds.
    pub seconds: f64,
    /// Its relative RMSE.
    pub rel_rmse: f32,
    /// The path tracer's relative RMSE at those seconds: interpolated log-log between its
    /// measured points, and beyond them extrapolated as Monte Carlo error falls, `t^-1/2`.
    pub path_tracer_rmse: f32,
}

/// The column names of `equal_time.csv`.
pub const EQUAL_TIME_COLUMNS: &str = "scene,quality,seconds,rel_rmse,path_tracer_rmse,ratio";

/// Each preset row against the path tracer's curve of its scene at the same seconds.
pub fn equal_time(rows: &[TradeRow], path_tracer: &[PathTracerRow]) -> Vec<EqualTimeRow> {
    rows.iter()
        .filter(|r| r.quality != "sweep")
        .filter_map(|r| {
            let mut curve: Vec<(f64, f64)> = path_tracer
                .iter()
                .filter(|p| p.scene == r.scene && p.seconds > 0.0 && p.rel_rmse > 0.0)
                .map(|p| (p.seconds.ln(), f64::from(p.rel_rmse).ln()))
                .collect();
            curve.sort_by(|a, b| a.0.total_cmp(&b.0));
            let t = r.seconds.max(1e-9).ln();
            let e = match curve.as_slice() {
                [] => return None,
                c if t <= c[0].0 => c[0].1 - 0.5 * (t - c[0].0),
                c if t >= c[c.len() - 1].0 => c[c.len() - 1].1 - 0.5 * (t - c[c.len() - 1].0),
                c => {
                    let k = c.windows(2).position(|w| t <= w[1].0).unwrap_or(0);
                    let (a, b) = (c[k], c[k + 1]);
                    let f = if b.0 > a.0 { (t - a.0) / (b.0 - a.0) } else { 0.0 };
                    a.1 + f * (b.1 - a.1)
                }
            };
            Some(EqualTimeRow {
                scene: r.scene.clone(),
                quality: r.quality.clone(),
                seconds: r.seconds,
                rel_rmse: r.rel_rmse,
                path_tracer_rmse: e.exp() as f32,
            })
        })
        .collect()
}

/// `equal_time.csv`.
pub fn equal_time_csv(rows: &[EqualTimeRow]) -> String {
    let mut s = String::from(EQUAL_TIME_COLUMNS);
    s.push('\n');
    for r in rows {
        let ratio = r.rel_rmse / r.path_tracer_rmse.max(f32::MIN_POSITIVE);
        let _ = writeln!(
            s,
            "{},{},{:.3},{:.4},{:.4},{:.2}",
            r.scene, r.quality, r.seconds, r.rel_rmse, r.path_tracer_rmse, ratio
        );
    }
    s
}

/// Everything one run measured.
#[derive(Clone, Debug, Default)]
pub struct TradeResult {
    /// The solver's renders.
    pub rows: Vec<TradeRow>,
    /// The path tracer's renders.
    pub path_tracer: Vec<PathTracerRow>,
}

/// A sample scene by name, or a glTF file.
pub fn load_scene(name: &str) -> Result<Scene, String> {
    let path = Path::new(name);
    if path.exists() {
        return load_path(path).map_err(|e| format!("{name}: {e}"));
    }
    let bytes = samples::get(name).ok_or_else(|| format!("{name}: no such file or sample scene"))?;
    load_slice(bytes).map_err(|e| format!("sample {name}: {e}"))
}

/// A file-name-safe form of a scene name (a path's stem).
fn stem(name: &str) -> String {
    let base = Path::new(name).file_stem().and_then(|s| s.to_str()).unwrap_or(name);
    base.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

/// Where the converged reference of `name` is cached.
pub fn reference_path(dir: &Path, name: &str, size: u32, spp: u32) -> PathBuf {
    dir.join(format!("ref-{}-{size}-{spp}.exr", stem(name)))
}

fn path_trace(scene: &Scene, size: u32, spp: u32, seed: u64) -> Image {
    let tracer = Tracer::new(scene);
    let params = ReferenceParams { width: size, height: size, spp, seed, ..ReferenceParams::default() };
    render_reference(scene, &tracer, &params, &|| false).expect("never cancelled")
}

/// The converged reference of `name`, loaded from the cache in `dir` or rendered (seed 1) and
/// cached there.
pub fn reference_image(dir: &Path, name: &str, scene: &Scene, size: u32, spp: u32) -> Result<Image, String> {
    let path = reference_path(dir, name, size, spp);
    if path.exists() {
        if let Ok(img) = Image::load_exr(&path) {
            if (img.width, img.height) == (size, size) {
                return Ok(img);
            }
        }
    }
    let img = path_trace(scene, size, spp, 1);
    img.save(&path).map_err(|e| e.to_string())?;
    Ok(img)
}

/// Render `scene` with `params` at `size` and judge it against `reference`.
pub fn measure(
    name: &str,
    quality: &str,
    scene: &Scene,
    params: SolverParams,
    size: u32,
    reference: &Image,
) -> Result<TradeRow, String> {
    let settings =
        RenderSettings { width: size, height: size, params: params.clone(), ..RenderSettings::default() };
    let r = render_scene(scene, &settings, &Silent).map_err(|e| format!("{name}: {e}"))?;
    let t = &r.stats.timings_s;
    Ok(TradeRow {
        scene: name.to_string(),
        quality: quality.to_string(),
        feps: params.feps,
        seps: params.seps,
        aeps: params.aeps,
        elements: r.stats.elements,
        triples: r.stats.triples,
        seconds: t.total,
        solve_seconds: t.refine + t.gather,
        peak_mb: r.stats.peak_mb,
        rel_rmse: relative_rmse(&r.image, reference),
        mean_ratio: r.image.mean_luminance() / reference.mean_luminance().max(f32::MIN_POSITIVE),
    })
}

/// The sweep and the presets of one scene.
pub fn sweep(
    name: &str,
    scene: &Scene,
    config: &TradeConfig,
    reference: &Image,
) -> Result<Vec<TradeRow>, String> {
    let mut rows = Vec::new();
    for &feps in &config.feps {
        for &aeps in &config.aeps {
            let params = SolverParams { feps, seps: feps, ceps: feps, aeps, ..Quality::Normal.params() };
            rows.push(measure(name, "sweep", scene, params, config.size, reference)?);
        }
    }
    let presets: &[(Quality, &str)] = if config.presets {
        &[(Quality::Draft, "draft"), (Quality::Normal, "normal"), (Quality::High, "high")]
    } else {
        &[]
    };
    for &(q, label) in presets {
        rows.push(measure(name, label, scene, q.params(), config.size, reference)?);
    }
    Ok(rows)
}

/// The path tracer's error against time for one scene (seed 2, independent of the reference's).
pub fn path_tracer_curve(
    name: &str,
    scene: &Scene,
    config: &TradeConfig,
    reference: &Image,
) -> Vec<PathTracerRow> {
    config
        .pt_spp
        .iter()
        .map(|&spp| {
            let t0 = Instant::now();
            let img = path_trace(scene, config.size, spp, 2);
            PathTracerRow {
                scene: name.to_string(),
                spp,
                seconds: t0.elapsed().as_secs_f64(),
                rel_rmse: relative_rmse(&img, reference),
            }
        })
        .collect()
}

/// `trade.csv` as text.
pub fn trade_csv(rows: &[TradeRow]) -> String {
    let mut s = format!("{TRADE_COLUMNS}\n");
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{:.4},{:.3},{:.5},{:.4}",
            r.scene,
            r.quality,
            r.feps,
            r.seps,
            r.aeps,
            r.elements,
            r.triples,
            r.seconds,
            r.peak_mb,
            r.rel_rmse,
            r.mean_ratio
        );
    }
    s
}

/// `pathtracer.csv` as text.
pub fn path_tracer_csv(rows: &[PathTracerRow]) -> String {
    let mut s = format!("{PATHTRACER_COLUMNS}\n");
    for r in rows {
        let _ = writeln!(s, "{},{},{:.4},{:.5}", r.scene, r.spp, r.seconds, r.rel_rmse);
    }
    s
}

/// For each row, whether it is on its scene's Pareto front of (seconds, rel_rmse): no other
/// render of the scene is both faster and more accurate.
pub fn pareto_front(rows: &[TradeRow]) -> Vec<bool> {
    rows.iter()
        .map(|r| {
            !rows.iter().any(|o| {
                o.scene == r.scene
                    && o.seconds <= r.seconds
                    && o.rel_rmse <= r.rel_rmse
                    && (o.seconds < r.seconds || o.rel_rmse < r.rel_rmse)
            })
        })
        .collect()
}

/// Run the whole measurement into `dir`: references (cached), `trade.csv`, `pathtracer.csv`.
/// `log` receives one line per finished render.
pub fn run(config: &TradeConfig, dir: &Path, log: &dyn Fn(&str)) -> Result<TradeResult, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut result = TradeResult::default();
    for name in &config.scenes {
        let scene = load_scene(name)?;
        let t0 = Instant::now();
        let reference = reference_image(dir, name, &scene, config.size, config.ref_spp)?;
        log(&format!("{name}: reference {:.1} s", t0.elapsed().as_secs_f64()));
        for row in sweep(name, &scene, config, &reference)? {
            log(&format!(
                "{name} {} feps={} aeps={}: {:.3} s, rel_rmse {:.4}, {} triples",
                row.quality, row.feps, row.aeps, row.seconds, row.rel_rmse, row.triples
            ));
            result.rows.push(row);
        }
        for row in path_tracer_curve(name, &scene, config, &reference) {
            log(&format!(
                "{name} path tracer {} spp: {:.3} s, rel_rmse {:.4}",
                row.spp, row.seconds, row.rel_rmse
            ));
            result.path_tracer.push(row);
        }
    }
    let write = |file: &str, text: String| {
        let p = dir.join(file);
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    write("trade.csv", trade_csv(&result.rows))?;
    write("pathtracer.csv", path_tracer_csv(&result.path_tracer))?;
    write("equal_time.csv", equal_time_csv(&equal_time(&result.rows, &result.path_tracer)))?;
    Ok(result)
}
