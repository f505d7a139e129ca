//! `trirad bench`: each measurement a function, its CSV on stdout, its plots in `--out`.

use std::time::Instant;

use trirad::pipeline::RenderSettings;
use trirad::scene::{samples, Scene};
use trirad::solver::Quality;

use super::render::{print_warnings, scene_warnings};
use crate::{load_scene, parse_size, BenchArgs, Measurement};

pub fn bench(args: &BenchArgs) -> Result<(), String> {
    match args.what {
        Measurement::Growth => bench_growth(args),
        Measurement::Solve => bench_solve(args),
        Measurement::Trade => bench_trade(args),
        Measurement::Scale => bench_scale(args),
    }
}

/// Triples against elements for the Figure 6 pairs, as CSV on stdout.
fn bench_growth(args: &BenchArgs) -> Result<(), String> {
    println!("scene,aeps,n,elements,triples");
    for name in ["fig6-parallel", "fig6-perpendicular", "fig6-oriented"] {
        let scene = load_bench_scene(name, args.quiet)?;
        let eps = if name.ends_with("oriented") { 0.005 } else { 0.1 };
        let pts = trirad::bench::growth(&scene, eps, 1e-2, 6).map_err(|e| e.to_string())?;
        for p in &pts {
            println!("{name},{},{},{},{}", p.aeps, p.n, p.elements, p.triples);
        }
        eprintln!(
            "{name}: log-log slope over the finest three points {:.3}",
            trirad::bench::log_log_slope(&pts, 3)
        );
    }
    Ok(())
}

/// Solve and image times of every sample scene at `draft` and `normal`, as CSV on stdout.
fn bench_solve(args: &BenchArgs) -> Result<(), String> {
    println!("scene,quality,elements,triples,solve_median_s,solve_min_s,image_s,peak_mb");
    for name in samples::names() {
        let scene = load_bench_scene(name, args.quiet)?;
        for quality in [Quality::Draft, Quality::Normal] {
            let settings = RenderSettings { params: quality.params(), ..RenderSettings::default() };
            let t = trirad::bench::solve_timing(name, &scene, &settings, 5).map_err(|e| e.to_string())?;
            println!(
                "{name},{quality:?},{},{},{:.4},{:.4},{:.3},{:.2}",
                t.elements, t.triples, t.median_s, t.min_s, t.image_s, t.peak_mb
            );
        }
    }
    Ok(())
}

/// The speed/accuracy sweep: CSV on stdout, plots and references in `--out`.
fn bench_trade(args: &BenchArgs) -> Result<(), String> {
    use trirad::bench::{plot, trade};
    let dir = args.out.as_deref().ok_or("bench trade needs --out DIR")?;
    let mut config = if args.quick { trade::TradeConfig::quick() } else { trade::TradeConfig::full() };
    if !args.scenes.is_empty() {
        config.scenes = trade::expand_scenes(&args.scenes);
    }
    config.size = args.size.unwrap_or(config.size);
    config.ref_spp = args.ref_spp.unwrap_or(config.ref_spp);
    // `trade::run` loads its scenes itself and keeps no warnings: loaded once more here,
    // they are said before the long sweep, not after it.
    for name in &config.scenes {
        warn_bench_scene(name, &trade::load_scene(name)?, args.quiet);
    }
    let t0 = Instant::now();
    let result =
        trade::run(&config, dir, &|line| eprintln!("[{:7.1} s] {line}", t0.elapsed().as_secs_f64()))?;
    plot::trade_plot(&dir.join("trade.png"), &result)?;
    let scene = load_bench_scene("fig6-parallel", args.quiet)?;
    let steps = if args.quick { 3 } else { 6 };
    let curves = trirad::bench::growth_by_exponent(&scene, &[25.0, 100.0, 500.0], 0.002, 1e-2, steps)
        .map_err(|e| e.to_string())?;
    plot::growth_plot(&dir.join("growth.png"), &curves)?;
    for (e, c) in &curves {
        let pts: Vec<String> = c.iter().map(|p| format!("n={} triples={}", p.n, p.triples)).collect();
        eprintln!(
            "growth exponent {e}: {}; log-log slope {:.3}",
            pts.join(", "),
            trirad::bench::log_log_slope(c, 3)
        );
    }
    if !plot::font_available() {
        eprintln!("no TrueType font found (set TRIRAD_PLOT_FONT): plots drawn without text");
    }
    print!("{}", trade::trade_csv(&result.rows));
    Ok(())
}

/// The scale rooms: links, times and memory against triangles.
fn bench_scale(args: &BenchArgs) -> Result<(), String> {
    use trirad::bench::{plot, scale};
    let sizes: Vec<usize> = if args.sizes.is_empty() {
        vec![1_000, 4_000, 16_000, 64_000, 256_000]
    } else {
        args.sizes
            .iter()
            .map(|s| parse_size(s).ok_or_else(|| format!("--sizes {s:?}: expected a count like 16k or 2000")))
            .collect::<Result<_, _>>()?
    };
    let quality = args.quality.unwrap_or(Quality::Draft);
    // A measurement, not a service: the bounds are the preset's, the limits the machine's.
    let params = trirad::solver::SolverParams {
        max_triples: 500_000_000,
        max_elements: 100_000_000,
        max_memory_mb: trirad::memory::machine_memory().map_or(16_000, |b| b / 1_000_000 * 3 / 4),
        ..quality.params()
    };
    let settings = RenderSettings {
        width: args.size.unwrap_or(128),
        height: args.size.unwrap_or(128),
        params,
        ..RenderSettings::default()
    };
    eprintln!(
        "scale: the room of scale-N at {} triangles, {quality:?}, {}x{}",
        sizes.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", "),
        settings.width,
        settings.height
    );
    let points = scale::run(&sizes, &settings, &|p| {
        eprintln!(
            "{} triangles: {} links, {} triples, {:.1} s, {:.0} MB hierarchy, {} MB heap peak",
            p.triangles,
            p.links,
            p.triples,
            p.seconds(),
            p.hierarchy_mb,
            p.heap_peak_mb.map_or("?".into(), |m| format!("{m:.0}"))
        )
    })
    .map_err(|e| e.to_string())?;
    if points.len() >= 3 {
        let heap = |p: &scale::ScalePoint| p.heap_peak_mb.unwrap_or(p.hierarchy_mb);
        eprintln!(
                "log-log slopes over the largest three sizes: seconds {:.2}, links + triples {:.2}, heap peak {:.2}",
                scale::slope(&points, 3, scale::ScalePoint::seconds),
                scale::slope(&points, 3, |p| p.all_links() as f64),
                scale::slope(&points, 3, heap)
            );
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        std::fs::write(dir.join("scale.csv"), scale::csv(&points))
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        plot::scale_plot(&dir.join("scale.png"), &points)?;
    }
    print!("{}", scale::csv(&points));
    Ok(())
}

/// [`load_scene`] for a benchmark, which may load several: its warnings name it.
fn load_bench_scene(name: &str, quiet: bool) -> Result<Scene, String> {
    let scene = load_scene(name)?;
    warn_bench_scene(name, &scene, quiet);
    Ok(scene)
}

fn warn_bench_scene(name: &str, scene: &Scene, quiet: bool) {
    let warnings: Vec<String> = scene_warnings(scene, &[]).iter().map(|w| format!("{name}: {w}")).collect();
    print_warnings(&warnings, quiet);
}
