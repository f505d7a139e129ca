//! `bench trade` on tiny scenes: the CSVs have their columns, error falls as the bounds
//! tighten, and the presets are ordered in work and in error.

use std::path::PathBuf;

use trirad::bench::trade::{self, TradeConfig, TradeRow, PATHTRACER_COLUMNS, TRADE_COLUMNS};

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trirad-trade-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn row<'a>(rows: &'a [TradeRow], quality: &str) -> &'a TradeRow {
    rows.iter().find(|r| r.quality == quality).unwrap_or_else(|| panic!("no {quality} row"))
}

#[test]
fn quick_sweep_writes_csvs_and_presets_are_ordered() {
    let dir = temp_dir("presets");
    let config = TradeConfig { scenes: vec!["fig9-alpha25".into()], ..TradeConfig::quick() };
    let result = trade::run(&config, &dir, &|_| {}).unwrap();

    let csv = std::fs::read_to_string(dir.join("trade.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(TRADE_COLUMNS));
    assert_eq!(lines.count(), config.feps.len() * config.aeps.len() + 3);
    assert_eq!(
        TRADE_COLUMNS,
        "scene,quality,feps,seps,aeps,elements,triples,seconds,peak_mb,rel_rmse,mean_ratio"
    );
    let pt = std::fs::read_to_string(dir.join("pathtracer.csv")).unwrap();
    assert_eq!(pt.lines().next(), Some(PATHTRACER_COLUMNS));
    assert_eq!(pt.lines().count(), 1 + config.pt_spp.len());
    assert!(dir.join("ref-fig9-alpha25-32-1024.exr").exists(), "the reference is cached");

    let (d, n, h) = (row(&result.rows, "draft"), row(&result.rows, "normal"), row(&result.rows, "high"));
    // Work is deterministic: compare counts, not seconds.
    assert!(
        d.triples <= n.triples && n.triples <= h.triples,
        "triples {} {} {}",
        d.triples,
        n.triples,
        h.triples
    );
    assert!(d.elements <= n.elements && n.elements <= h.elements);
    assert!(
        d.rel_rmse > n.rel_rmse && n.rel_rmse > h.rel_rmse,
        "{} {} {}",
        d.rel_rmse,
        n.rel_rmse,
        h.rel_rmse
    );
    for r in &result.rows {
        assert!(r.rel_rmse.is_finite() && r.mean_ratio > 0.5 && r.mean_ratio < 2.0, "{r:?}");
    }
    // The path tracer's error falls with samples.
    assert!(result.path_tracer[0].rel_rmse > result.path_tracer.last().unwrap().rel_rmse);

    // A second run reuses the cached reference and measures the same work.
    let again = trade::run(&config, &dir, &|_| {}).unwrap();
    assert_eq!(
        again.rows.iter().map(|r| r.triples).collect::<Vec<_>>(),
        result.rows.iter().map(|r| r.triples).collect::<Vec<_>>()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn error_falls_as_the_bounds_tighten() {
    let dir = temp_dir("sweep");
    let config = TradeConfig {
        scenes: vec!["cornell".into()],
        presets: false,
        pt_spp: vec![4],
        ..TradeConfig::quick()
    };
    let result = trade::run(&config, &dir, &|_| {}).unwrap();
    let loosest = &result.rows[0];
    let tightest = result.rows.last().unwrap();
    assert_eq!((loosest.feps, loosest.aeps), (0.1, 3e-3));
    assert_eq!((tightest.feps, tightest.aeps), (0.02, 1e-3));
    assert!(tightest.rel_rmse < loosest.rel_rmse, "{} !< {}", tightest.rel_rmse, loosest.rel_rmse);
    assert!(tightest.triples > loosest.triples);
    let front = trade::pareto_front(&result.rows);
    // Whatever the machine's noise did to the timings, the fastest render is never dominated.
    let fastest = (0..result.rows.len())
        .min_by(|&a, &b| result.rows[a].seconds.total_cmp(&result.rows[b].seconds))
        .expect("rows");
    assert!(front[fastest], "the fastest render is on the front");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn equal_time_interpolates_the_path_tracer_and_extrapolates_as_monte_carlo() {
    use trade::{equal_time, PathTracerRow};
    let preset = |quality: &str, seconds: f64| TradeRow {
        scene: "s".into(),
        quality: quality.into(),
        feps: 0.0,
        seps: 0.0,
        aeps: 0.0,
        elements: 0,
        triples: 0,
        seconds,
        solve_seconds: 0.0,
        peak_mb: 0.0,
        rel_rmse: 0.05,
        mean_ratio: 1.0,
    };
    let pt =
        |spp: u32, seconds: f64, rel_rmse: f32| PathTracerRow { scene: "s".into(), spp, seconds, rel_rmse };
    // Error 0.4 at 1 s and 0.1 at 16 s: the log-log line has slope -1/2.
    let curve = [pt(4, 1.0, 0.4), pt(64, 16.0, 0.1)];
    let rows = [preset("draft", 4.0), preset("normal", 64.0), preset("sweep", 4.0), preset("high", 0.25)];
    let got = equal_time(&rows, &curve);
    assert_eq!(got.iter().map(|r| r.quality.as_str()).collect::<Vec<_>>(), ["draft", "normal", "high"]);
    for (r, want) in got.iter().zip([0.2f32, 0.05, 0.8]) {
        assert!(
            (r.path_tracer_rmse - want).abs() < 1e-4 * want.max(1.0),
            "{}: {} against {want}",
            r.quality,
            r.path_tracer_rmse
        );
    }
    let csv = trade::equal_time_csv(&got);
    assert_eq!(csv.lines().next(), Some(trade::EQUAL_TIME_COLUMNS));
    assert!(csv.lines().nth(2).is_some_and(|l| l.ends_with(",1.00")), "{csv}");
}
