//! Counters for `GET /metrics`, written out by hand in the Prometheus text format.

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Upper bounds (seconds) of the solve-time histogram buckets.
const BUCKETS: [f64; 10] = [0.01, 0.05, 0.1, 0.5, 1.0, 5.0, 10.0, 30.0, 60.0, 300.0];

/// Service-wide counters (the gauges are read from the registries when rendering).
#[derive(Default)]
pub struct Metrics {
    /// Renders that reused a cached hierarchy.
    pub cache_hits: AtomicU64,
    /// Renders that had to refine.
    pub cache_misses: AtomicU64,
    /// Hierarchies dropped to stay under the cache's byte bound.
    pub cache_evictions: AtomicU64,
    /// Render requests refused because the queue was full (or the service shutting down).
    pub rejected: AtomicU64,
    /// Mesh pictures drawn (each on the first request for it).
    pub mesh_pictures: AtomicU64,
    /// Renders made by re-weighing a kept view (same hierarchy, camera and size): no shading.
    pub views_reused: AtomicU64,
    solve_buckets: [AtomicU64; BUCKETS.len()],
    solve_count: AtomicU64,
    solve_sum_us: AtomicU64,
}

/// The gauges read at scrape time.
pub struct Gauges {
    /// Jobs per state, in the order of [`crate::service::jobs::Status::ALL`].
    pub jobs: Vec<(&'static str, usize)>,
    /// Jobs waiting for a worker.
    pub queue_length: usize,
    /// Bytes held by the hierarchy cache.
    pub cache_bytes: u64,
    /// Hierarchies in the cache.
    pub cache_entries: u64,
    /// Registered scenes.
    pub scenes: usize,
    /// Bytes of images the finished jobs hold.
    pub finished_bytes: u64,
}

impl Metrics {
    /// Record one solve (refine plus gather) that took `seconds`.
    pub fn observe_solve(&self, seconds: f64) {
        for (i, b) in BUCKETS.iter().enumerate() {
            if seconds <= *b {
                self.solve_buckets[i].fetch_add(1, Relaxed);
            }
        }
        self.solve_count.fetch_add(1, Relaxed);
        self.solve_sum_us.fetch_add((seconds * 1e6) as u64, Relaxed);
    }

    /// The text exposition (format 0.0.4).
    pub fn render(&self, g: &Gauges) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# HELP trirad_jobs Render jobs by state.\n# TYPE trirad_jobs gauge");
        for (state, n) in &g.jobs {
            let _ = writeln!(s, "trirad_jobs{{state=\"{state}\"}} {n}");
        }
        let gauge = |s: &mut String, name: &str, help: &str, v: u64| {
            let _ = writeln!(s, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {v}");
        };
        let counter = |s: &mut String, name: &str, help: &str, v: u64| {
            let _ = writeln!(s, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}");
        };
        gauge(&mut s, "trirad_queue_length", "Jobs waiting for a worker.", g.queue_length as u64);
        gauge(&mut s, "trirad_scenes", "Registered scenes.", g.scenes as u64);
        gauge(&mut s, "trirad_finished_bytes", "Bytes of images finished jobs hold.", g.finished_bytes);
        gauge(&mut s, "trirad_cache_bytes", "Bytes of cached hierarchies.", g.cache_bytes);
        gauge(&mut s, "trirad_cache_entries", "Cached hierarchies.", g.cache_entries);
        counter(
            &mut s,
            "trirad_cache_hits_total",
            "Renders that reused a cached hierarchy.",
            self.cache_hits.load(Relaxed),
        );
        counter(
            &mut s,
            "trirad_cache_misses_total",
            "Renders that refined.",
            self.cache_misses.load(Relaxed),
        );
        counter(
            &mut s,
            "trirad_cache_evictions_total",
            "Hierarchies evicted by size.",
            self.cache_evictions.load(Relaxed),
        );
        counter(
            &mut s,
            "trirad_rejected_total",
            "Renders refused with 429 or 503.",
            self.rejected.load(Relaxed),
        );
        counter(
            &mut s,
            "trirad_mesh_pictures_total",
            "Mesh pictures drawn (on first request).",
            self.mesh_pictures.load(Relaxed),
        );
        counter(
            &mut s,
            "trirad_views_reused_total",
            "Renders that re-weighed a kept view instead of shading.",
            self.views_reused.load(Relaxed),
        );
        let _ = writeln!(
            s,
            "# HELP trirad_solve_seconds Refinement plus gathering time per solve.\n# TYPE trirad_solve_seconds histogram"
        );
        for (i, b) in BUCKETS.iter().enumerate() {
            let _ = writeln!(
                s,
                "trirad_solve_seconds_bucket{{le=\"{b}\"}} {}",
                self.solve_buckets[i].load(Relaxed)
            );
        }
        let count = self.solve_count.load(Relaxed);
        let _ = writeln!(s, "trirad_solve_seconds_bucket{{le=\"+Inf\"}} {count}");
        let _ = writeln!(s, "trirad_solve_seconds_sum {}", self.solve_sum_us.load(Relaxed) as f64 / 1e6);
        let _ = writeln!(s, "trirad_solve_seconds_count {count}");
        s
    }
}
