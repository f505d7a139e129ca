//! The service under a small memory budget: renders of a scene far over it,
//! at every quality, fail with an error naming the budget; the service answers all along, a
//! small render queued beside each finishes, and the process's peak resident memory stays
//! within the budget plus a stated margin.
//!
//! This file holds a single test: it watches one child process's memory.

#![cfg(unix)]

mod common;

use std::time::{Duration, Instant};

use common::server::{client, status, submit, Server};
use serde_json::{json, Value};

/// The service's budget (`--max-memory-mb`), with a 64 MB cache and 16 MB of finished images:
/// a render may hold 320 MB.
const BUDGET_MB: f64 = 400.0;

/// What the process may hold past the budget: what no estimate counts (the scene and its
/// tracer, the runtime, thread stacks, the allocator's slack).
const MARGIN_MB: f64 = 150.0;

fn wait_done(c: &reqwest::blocking::Client, base: &str, id: &str) -> Value {
    let t0 = Instant::now();
    loop {
        let s = status(c, base, id);
        if ["done", "failed", "cancelled"].contains(&s["status"].as_str().unwrap_or("")) {
            return s;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "render {id} never ended: {s}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn renders_far_over_the_memory_budget_fail_and_the_service_stays_up_within_it() {
    let budget = format!("{BUDGET_MB}");
    let server = Server::start(&[
        "--workers",
        "1",
        "--max-memory-mb",
        &budget,
        "--cache-mb",
        "64",
        "--finished-mb",
        "16",
    ]);
    let (c, base) = (client(), server.base.clone());
    // The scale benchmark's room at 16,000 triangles: a draft render of it holds 660 MB.
    let glb = trirad::scene::export::to_glb(&trirad::bench::scale::scale_scene(16_000));
    let r = c
        .post(format!("{base}/v1/scenes"))
        .header("content-type", "model/gltf-binary")
        .body(glb)
        .send()
        .unwrap();
    assert_eq!(r.status(), reqwest::StatusCode::CREATED);
    let scene = r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string();
    for quality in ["draft", "normal", "high"] {
        let big =
            submit(&c, &base, &json!({"scene": scene, "width": 128, "height": 128, "quality": quality}));
        let small =
            submit(&c, &base, &json!({"scene": "cornell", "width": 32, "height": 32, "quality": "draft"}));
        let r = c.get(format!("{base}/healthz")).send().unwrap();
        assert_eq!(r.status(), reqwest::StatusCode::OK, "the service answers while the big render runs");
        let done = wait_done(&c, &base, &big);
        assert_eq!(done["status"], "failed", "{quality}: {done}");
        let error = done["error"].as_str().unwrap_or("");
        assert!(error.contains("MB"), "{quality}: the error names the memory limit: {error}");
        let after = wait_done(&c, &base, &small);
        assert_eq!(after["status"], "done", "{quality}: the small render beside it finishes: {after}");
        let peak = server.peak_rss_mb().expect("the child's peak memory is readable");
        eprintln!("{quality}: {error}; peak RSS so far {peak:.0} MB");
        assert!(
            peak < BUDGET_MB + MARGIN_MB,
            "{quality}: peak RSS {peak:.0} MB past {BUDGET_MB} + {MARGIN_MB} MB"
        );
    }
}
