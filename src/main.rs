//! The `trirad` command line: thin over the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use trirad::pipeline::RenderSettings;
use trirad::scene::{load_path, load_slice, samples, Scene};
use trirad::solver::Quality;

use cli::bench::bench;
use cli::compare::{compare, parse_region};
use cli::render::{reference, render};

mod cli {
    pub mod bench;
    pub mod compare;
    pub mod progress;
    pub mod render;
}
use trirad::Rgb;

#[derive(Parser)]
#[command(
    name = "trirad",
    version,
    about = "Glossy and diffuse global illumination by hierarchical three-point transport"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// `trirad serve`: every flag has a `TRIRAD_*` environment fallback (a flag wins).
#[derive(clap::Args, Clone)]
struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "TRIRAD_ADDR", default_value = "127.0.0.1:8080")]
    addr: String,
    /// Render jobs run at once [default: 1 on two cores or fewer, else half the cores].
    #[arg(long, env = "TRIRAD_WORKERS", value_parser = clap::value_parser!(u32).range(1..=1024))]
    workers: Option<u32>,
    /// Hierarchy cache size in MB (three quarters for hierarchies, a quarter for kept views).
    #[arg(long, env = "TRIRAD_CACHE_MB", default_value_t = 512)]
    cache_mb: u64,
    /// Worker threads for the solver (default: RAYON_NUM_THREADS, else all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Largest request body (a scene upload), in MB.
    #[arg(long, env = "TRIRAD_MAX_BODY_MB", default_value_t = 64,
          value_parser = clap::value_parser!(u64).range(1..=4096))]
    max_body_mb: u64,
    /// Largest JSON request body (a render request), in KB.
    #[arg(long, env = "TRIRAD_MAX_JSON_KB", default_value_t = 1024,
          value_parser = clap::value_parser!(u64).range(1..=1_048_576))]
    max_json_kb: u64,
    /// Log lines as text or as one JSON object each (on stderr; colours only on a terminal).
    #[arg(long, env = "TRIRAD_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
    /// Most input patches (polygons after import) of an uploaded scene.
    #[arg(long, env = "TRIRAD_MAX_SCENE_PATCHES", default_value_t = 200_000,
          value_parser = clap::value_parser!(u64).range(1..=2_000_000))]
    max_scene_patches: u64,
    /// Most elements (leaf patches) one render's refinement may create.
    #[arg(long, env = "TRIRAD_MAX_ELEMENTS", default_value_t = 2_000_000,
          value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    max_elements: u64,
    /// Most linked triples one render's refinement may create.
    #[arg(long, env = "TRIRAD_MAX_TRIPLES", default_value_t = 20_000_000,
          value_parser = clap::value_parser!(u64).range(1..=1_000_000_000))]
    max_triples: u64,
    /// Most megabytes the links of one render's refinement may take; past it the job fails.
    #[arg(long, env = "TRIRAD_MAX_JOB_MEMORY_MB", default_value_t = 4096,
          value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    max_job_memory_mb: u64,
    /// Most megabytes of heap the whole service may hold (renders, cache, finished images)
    /// [default: three quarters of the machine's memory]; each render may take at most its
    /// share beside the cache, (this - cache) / workers, and a render that finds the process
    /// past this fails naming it.
    #[arg(long, env = "TRIRAD_MAX_MEMORY_MB", value_parser = clap::value_parser!(u64).range(64..=100_000_000))]
    max_memory_mb: Option<u64>,
    /// Most seconds one render may run; then it fails naming this limit.
    #[arg(long, env = "TRIRAD_JOB_TIMEOUT_S", default_value_t = 600.0, value_parser = positive_seconds)]
    job_timeout_s: f64,
    /// Most renders waiting for a worker; more are refused with 429 and Retry-After.
    #[arg(long, env = "TRIRAD_MAX_QUEUE", default_value_t = 64,
          value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    max_queue: u64,
    /// Largest image width and height.
    #[arg(long, env = "TRIRAD_MAX_IMAGE_SIDE", default_value_t = 4096,
          value_parser = clap::value_parser!(u32).range(1..=4096))]
    max_image_side: u32,
    /// Seconds a finished render and its images are kept.
    #[arg(long, env = "TRIRAD_FINISHED_TTL_S", default_value_t = 3600.0, value_parser = positive_seconds)]
    finished_ttl_s: f64,
    /// Most finished renders kept (the oldest are forgotten first).
    #[arg(long, env = "TRIRAD_MAX_FINISHED", default_value_t = 256,
          value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    max_finished: u64,
    /// Most MB of images the finished renders may hold (the oldest are forgotten first).
    #[arg(long, env = "TRIRAD_FINISHED_MB", default_value_t = 1024,
          value_parser = clap::value_parser!(u64).range(1..=1 << 30))]
    finished_mb: u64,
    /// Seconds running renders may go on after SIGTERM before they are cancelled (queued
    /// renders are cancelled at once).
    #[arg(long, env = "TRIRAD_SHUTDOWN_GRACE_S", default_value_t = 10.0, value_parser = non_negative_seconds)]
    shutdown_grace_s: f64,
    /// Keep uploaded scenes and renders in DIR across restarts (made if missing) [default:
    /// none, all in memory]. Renders cut off by a stop come back failed.
    #[arg(long, env = "TRIRAD_DATA_DIR", value_name = "DIR")]
    data_dir: Option<PathBuf>,
    /// Require an API key on every route but /healthz (`Authorization: Bearer KEY` or
    /// `X-Api-Key: KEY`): FILE holds one key a line (`sha256:<hex>` for a key's hash, `#`
    /// comments); each key sees only its own scenes and renders, and the samples [default: open].
    #[arg(long, env = "TRIRAD_API_KEYS_FILE", value_name = "FILE")]
    api_keys_file: Option<PathBuf>,
}

/// `trirad` with no subcommand: `serve` with its defaults and environment.
#[derive(Parser)]
struct ServeOnly {
    #[command(flatten)]
    args: ServeArgs,
}

fn seconds(s: &str, min_exclusive: bool) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("{s:?} is not a number of seconds"))?;
    let ok = v.is_finite() && v <= 1e9 && if min_exclusive { v > 0.0 } else { v >= 0.0 };
    if ok {
        Ok(v)
    } else if min_exclusive {
        Err(format!("{s} must be a positive number of seconds"))
    } else {
        Err(format!("{s} must be a non-negative number of seconds"))
    }
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    seconds(s, true)
}

fn non_negative_seconds(s: &str) -> Result<f64, String> {
    seconds(s, false)
}

#[derive(Subcommand)]
enum Command {
    /// Serve the HTTP API (the default).
    Serve(ServeArgs),
    /// Render one image.
    Render(RenderArgs),
    /// Measurements: `growth` (triples against n for the Figure 6 pairs), `solve` (solve and
    /// image times of every sample scene at draft and normal quality, 256x256, median of 5).
    ///
    /// `trade` sweeps Feps = Seps, Aeps and the presets on sample scenes against a converged
    /// path-traced reference and writes DIR/trade.csv, pathtracer.csv, trade.png, growth.png.
    /// `scale` renders the scale-N rooms (1k to 256k triangles by default) and prints their
    /// links, times and memory, with DIR/scale.csv and scale.png given --out.
    Bench(BenchArgs),
    /// Path-trace a converged Monte Carlo reference (same camera and pixel filter as render).
    Reference(ReferenceArgs),
    /// Compare two EXR images: relative RMSE (clamped to 1) and mean-luminance ratio.
    Compare {
        /// The image to judge (.exr).
        image: PathBuf,
        /// The reference (.exr).
        reference: PathBuf,
        /// Write the signed difference as a picture (red: image brighter, blue: darker;
        /// full colour at half the reference's mean).
        #[arg(long)]
        diff: Option<PathBuf>,
        /// Also the relative RMSE of the means of N x N pixel blocks ("block_rel_rmse"): the
        /// error left when single pixels (edges, sampling noise) are averaged out.
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
        block: Option<u32>,
        /// Also the mean-luminance ratio inside columns X0..X1, rows Y0..Y1 ("region_ratio").
        #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_region)]
        region: Option<[u32; 4]>,
    },
    /// List the sample scenes.
    Samples,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Which measurement.
    #[arg(value_enum)]
    what: Measurement,
    /// Worker threads.
    #[arg(long)]
    threads: Option<usize>,
    /// trade: output folder (references are cached there); scale: where scale.csv and
    /// scale.png go.
    #[arg(long)]
    out: Option<PathBuf>,
    /// trade: comma-separated scene names or paths (default cornell,fig9-alpha100,cube-slabs;
    /// `glossy`: the glossy suite of scenes/glossy/, run from the checkout).
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<String>,
    /// trade, scale: image width and height (default 128; 32 with --quick).
    #[arg(long)]
    size: Option<u32>,
    /// trade: samples per pixel of the converged reference (default 1024, also with --quick).
    #[arg(long)]
    ref_spp: Option<u32>,
    /// trade: tiny images, a small reference and a reduced sweep (for tests).
    #[arg(long)]
    quick: bool,
    /// scale: triangle counts of the rooms (default 1k,4k,16k,64k,256k).
    #[arg(long, value_delimiter = ',')]
    sizes: Vec<String>,
    /// scale: the preset (default draft).
    #[arg(long)]
    quality: Option<Quality>,
    /// Print no warnings about the scenes (errors still print).
    #[arg(long)]
    quiet: bool,
}

/// The measurements of `trirad bench`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Measurement {
    /// Triples against elements for the Figure 6 pairs.
    Growth,
    /// Solve and image times of every sample scene.
    Solve,
    /// The speed/accuracy sweep against a converged reference.
    Trade,
    /// The scale rooms, 1k to 256k triangles.
    Scale,
}

#[derive(clap::Args)]
struct ReferenceArgs {
    /// A .gltf/.glb path or the name of a sample scene.
    scene: String,
    /// Output image (.exr or .png); repeatable.
    #[arg(long = "out", required = true)]
    out: Vec<PathBuf>,
    /// Samples per pixel.
    #[arg(long, default_value_t = 256)]
    spp: u32,
    #[arg(long, default_value_t = 256)]
    width: u32,
    #[arg(long, default_value_t = 256)]
    height: u32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Longest path in bounces (1: direct light only).
    #[arg(long, default_value_t = 64)]
    max_depth: u32,
    #[command(flatten)]
    light: LightArgs,
    /// Worker threads (default: RAYON_NUM_THREADS, else all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print no warnings about the scene or the lights (errors still print).
    #[arg(long)]
    quiet: bool,
}

/// The light of a render or a reference, the same for both.
#[derive(clap::Args)]
struct LightArgs {
    /// Emission override, NAME=R,G,B (material, node or light name; `sky` for the sky);
    /// repeatable.
    #[arg(long = "light")]
    lights: Vec<String>,
    /// An environment radiance seen by rays that leave the scene: R,G,B, or ZR,ZG,ZB:HR,HG,HB
    /// for a zenith and a horizon colour (linear in height between).
    #[arg(long)]
    sky: Option<String>,
    /// Exposure of PNG output in stops (the radiance times 2^STOPS before the clamp to 1);
    /// EXR output stays linear.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    exposure: f32,
    /// A camera replacing the scene's: PX,PY,PZ:TX,TY,TZ[:YFOV_DEG], a position and a target in
    /// the file's coordinates (up is +y), and the vertical field of view in degrees (else the
    /// scene camera's)
    #[arg(long, allow_hyphen_values = true)]
    camera: Option<String>,
}

impl LightArgs {
    /// `settings` with these lights, sky, exposure and camera (over `scene`).
    fn apply(&self, settings: RenderSettings, scene: &Scene) -> Result<RenderSettings, String> {
        Ok(RenderSettings {
            lights: self.lights.iter().map(|s| parse_light(s)).collect::<Result<_, _>>()?,
            sky: self.sky.as_deref().map(trirad::scene::Sky::parse).transpose()?,
            exposure: self.exposure,
            camera: self.camera.as_deref().map(|c| parse_camera(c, scene)).transpose()?,
            ..settings
        })
    }
}

/// `--camera PX,PY,PZ:TX,TY,TZ[:YFOV_DEG]` over `scene`.
fn parse_camera(s: &str, scene: &Scene) -> Result<trirad::scene::Camera, String> {
    let bad = |why: &str| format!("--camera {s:?}: {why} (expected PX,PY,PZ:TX,TY,TZ[:YFOV_DEG])");
    let point = |p: &str| -> Result<glam::DVec3, String> {
        let v: Vec<f64> = p
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("not numbers"))?;
        match v[..] {
            [x, y, z] if v.iter().all(|c| c.abs() <= trirad::scene::MAX_CAMERA_COORDINATE) => {
                Ok(glam::DVec3::new(x, y, z))
            }
            [_, _, _] => Err(bad("a coordinate out of range")),
            _ => Err(bad("a point has three coordinates")),
        }
    };
    let parts: Vec<&str> = s.split(':').collect();
    let (position, target, yfov) = match parts[..] {
        [p, t] => (point(p)?, point(t)?, scene.camera.yfov),
        [p, t, f] => {
            let deg: f32 = f.trim().parse().map_err(|_| bad("the field of view is not a number"))?;
            if !(0.01..=179.9).contains(&deg) {
                return Err(bad("the field of view must be in 0.01..=179.9 degrees"));
            }
            (point(p)?, point(t)?, deg.to_radians())
        }
        _ => return Err(bad("two or three parts")),
    };
    trirad::scene::Camera::look_at_in_file((position, target, glam::DVec3::Y), yfov, scene.origin)
        .map_err(|e| format!("--camera {s:?}: {e}"))
}

#[derive(clap::Args)]
struct RenderArgs {
    /// A .gltf/.glb path or the name of a sample scene.
    scene: String,
    /// Output image (.png or .exr); repeat for several.
    #[arg(long = "out", required = true)]
    out: Vec<PathBuf>,
    #[arg(long, default_value_t = 256)]
    width: u32,
    #[arg(long, default_value_t = 256)]
    height: u32,
    /// draft, normal or high.
    #[arg(long, default_value = "normal")]
    quality: Quality,
    #[arg(long)]
    feps: Option<f32>,
    #[arg(long)]
    seps: Option<f32>,
    /// Bound on the secant (grazing) part of the reflection error; defaults to --seps.
    #[arg(long)]
    ceps: Option<f32>,
    /// Smallest splittable area, as a fraction of the scene's total surface area.
    #[arg(long)]
    aeps: Option<f32>,
    #[arg(long)]
    max_iterations: Option<u32>,
    /// Share of an element's light under which a link is taken at the element's value in the
    /// image instead of being re-evaluated per pixel.
    #[arg(long)]
    detail_share: Option<f32>,
    /// Final gather rays per side per eye sample where cluster links light a surface (0: take
    /// the element's radiance there).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=64))]
    final_gather: Option<u32>,
    /// Most further bounces a final gather ray takes where it meets a surface nearer than the
    /// element there is large (0: read the element's indirect light).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=8))]
    gather_bounces: Option<u32>,
    /// Rays per side per element by which surfaces that cluster links light gather their
    /// indirect light (0: through their links).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=16))]
    ray_links: Option<u32>,
    /// Weigh refinement by what the camera sees (view) or refine the whole scene alike (off)
    #[arg(long)]
    importance: Option<trirad::solver::ImportanceMode>,
    /// Seed of the jittered sampling.
    #[arg(long)]
    seed: Option<u64>,
    /// Most linked triples the refinement may create; past it the render fails naming it.
    #[arg(long, default_value_t = 200_000_000, value_parser = clap::value_parser!(u64).range(1..))]
    max_triples: u64,
    /// Most megabytes the refinement's links may take [default: three quarters of the
    /// machine's memory]; past it the render fails naming it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    max_memory_mb: Option<u64>,
    #[command(flatten)]
    light: LightArgs,
    /// Write the statistics as JSON.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Write the element mesh over the image as PNG.
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Worker threads (default: RAYON_NUM_THREADS, else all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print progress on stderr: a bar on a terminal, else a line per phase and per tenth of it.
    #[arg(long)]
    progress: bool,
    /// Print no warnings about the scene or the lights (errors still print).
    #[arg(long)]
    quiet: bool,
}

/// Counts the heap, so that renders can check the process against its memory budget.
#[global_allocator]
static ALLOCATOR: trirad::memory::CountingAlloc = trirad::memory::CountingAlloc;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        None => match ServeOnly::try_parse_from(["trirad"]) {
            Ok(s) => serve(s.args),
            Err(e) => Err(e.to_string().trim_end().to_string()),
        },
        Some(Command::Serve(a)) => serve(a),
        Some(Command::Render(a)) => render(a),
        Some(Command::Bench(a)) => set_threads(a.threads).and_then(|_| bench(&a)),
        Some(Command::Reference(a)) => reference(a),
        Some(Command::Compare { image, reference, diff, block, region }) => {
            compare(&image, &reference, diff.as_deref(), block, region)
        }
        Some(Command::Samples) => {
            for n in samples::names() {
                println!("{n}");
            }
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("trirad: {msg}");
            ExitCode::FAILURE
        }
    }
}

fn set_threads(threads: Option<usize>) -> Result<(), String> {
    if let Some(n) = threads {
        if n == 0 || n > 1024 {
            return Err(format!("--threads must be in 1..=1024, got {n}"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| format!("thread pool: {e}"))?;
    }
    Ok(())
}

/// A path, or the name of a sample scene.
pub fn load_scene(name: &str) -> Result<Scene, String> {
    let path = Path::new(name);
    if path.exists() {
        return load_path(path).map_err(|e| format!("{name}: {e}"));
    }
    if let Some(size) = name.strip_prefix("scale-") {
        let triangles = parse_size(size).ok_or_else(|| {
            format!("{name}: a scale scene is named by its triangle count, as scale-16k or scale-2000")
        })?;
        return Ok(trirad::bench::scale::scale_scene(triangles));
    }
    match samples::get(name) {
        Some(bytes) => load_slice(bytes).map_err(|e| format!("sample {name}: {e}")),
        None => Err(format!(
            "{name}: no such file, and no sample scene of that name (samples: {}; and the scale \
             benchmark's rooms scale-1k to scale-256k)",
            samples::names().join(", ")
        )),
    }
}

/// How the service writes its log.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object a line.
    Json,
}

/// A count like `16k` or `2000`, at most 4 million.
fn parse_size(s: &str) -> Option<usize> {
    let (digits, scale) = match s.strip_suffix('k') {
        Some(d) => (d, 1000),
        None => (s, 1),
    };
    let n = digits.parse::<usize>().ok()?.checked_mul(scale)?;
    (1..=4_000_000).contains(&n).then_some(n)
}

fn parse_light(s: &str) -> Result<(String, Rgb), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("--light {s:?}: expected NAME=R,G,B"))?;
    let colour = Rgb::parse(value).map_err(|e| format!("--light {s:?}: {e}"))?;
    Ok((name.to_string(), colour))
}

fn serve(a: ServeArgs) -> Result<(), String> {
    use std::time::Duration;
    set_threads(a.threads)?;
    let size = |v: u64| usize::try_from(v).unwrap_or(usize::MAX);
    let limits = trirad::service::Limits {
        body_bytes: size(a.max_body_mb.saturating_mul(1 << 20)),
        json_body_bytes: size(a.max_json_kb.saturating_mul(1 << 10)),
        scene_patches: size(a.max_scene_patches),
        max_elements: size(a.max_elements),
        max_triples: size(a.max_triples),
        max_job_memory_mb: size(a.max_job_memory_mb),
        max_memory_mb: a.max_memory_mb.map_or_else(trirad::service::default_memory_mb, size),
        max_queue: size(a.max_queue),
        max_dimension: a.max_image_side,
        job_timeout: Duration::from_secs_f64(a.job_timeout_s),
        finished_ttl: Duration::from_secs_f64(a.finished_ttl_s),
        max_finished: size(a.max_finished),
        finished_bytes: a.finished_mb.saturating_mul(1 << 20),
    };
    let config = trirad::service::Config {
        addr: a.addr,
        workers: a.workers.map_or_else(trirad::service::default_workers, |w| w as usize),
        cache_mb: a.cache_mb,
        shutdown_grace: Duration::from_secs_f64(a.shutdown_grace_s),
        limits,
        data_dir: a.data_dir,
        api_keys: a.api_keys_file.as_deref().map(trirad::service::ApiKeys::load).transpose()?,
        log_json: a.log_format == LogFormat::Json,
    };
    trirad::service::serve(config)
}
