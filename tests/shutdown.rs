//! Graceful shutdown of the real `trirad serve` process on SIGTERM: queued renders are
//! cancelled at once, running ones get `--shutdown-grace-s` to finish and are cancelled after
//! it, new renders are refused with `503` meanwhile, and the process exits with success.

#![cfg(unix)]

mod common;

use std::time::{Duration, Instant};

use common::server::{client, follow, status, submit, wait_running, Server};
use serde_json::json;

#[test]
fn sigterm_cancels_jobs_past_the_grace_and_exits_with_success() {
    let mut server = Server::start(&["--workers", "1", "--shutdown-grace-s", "0.5"]);
    let (c, base) = (client(), server.base.clone());
    let slow = json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"});
    let running = submit(&c, &base, &slow);
    let queued = submit(&c, &base, &slow);
    wait_running(&c, &base, &running);
    let (on_worker, in_queue) = (follow(&base, &running), follow(&base, &queued));
    let t0 = Instant::now();
    server.sigterm();
    let (exit, took) = server.wait_exit(Duration::from_secs(8));
    assert!(exit.success(), "exit status {exit:?}");
    // 0.5 s of grace, then the solver stops within a second of the cancel.
    assert!(took < Duration::from_secs(5), "exit took {took:?}");
    let last = in_queue.join().unwrap();
    assert_eq!(last["status"], "cancelled", "{last}");
    assert!(last["error"].as_str().unwrap().contains("shutting down"), "{last}");
    let last = on_worker.join().unwrap();
    assert_eq!(last["status"], "cancelled", "{last}");
    let error = last["error"].as_str().unwrap();
    assert!(error.contains("shutting down") && error.contains("0.5 s grace"), "{error}");
    assert!(t0.elapsed() < Duration::from_secs(6));
    let log = server.log_lines().join("\n");
    assert!(log.contains("no job left running"), "{log}");
}

#[test]
fn sigterm_lets_a_running_job_finish_within_the_grace_and_refuses_new_ones() {
    let mut server = Server::start(&["--workers", "1", "--shutdown-grace-s", "60"]);
    let (c, base) = (client(), server.base.clone());
    // About a second or two on two cores: long enough to be running when the signal comes.
    let job =
        submit(&c, &base, &json!({"scene": "cornell", "width": 256, "height": 256, "quality": "normal"}));
    wait_running(&c, &base, &job);
    let events = follow(&base, &job);
    server.sigterm();
    // Let the signal reach the runtime; the job has a second or more to go.
    std::thread::sleep(Duration::from_millis(200));
    // While the job drains the service still answers, but takes no new render.
    assert_eq!(status(&c, &base, &job)["status"], "running", "the job should still be running");
    let r = c.post(format!("{base}/v1/renders")).json(&json!({"scene": "cornell"})).send().unwrap();
    assert_eq!(r.status(), reqwest::StatusCode::SERVICE_UNAVAILABLE);
    assert!(r.headers().contains_key("retry-after"));
    assert!(r.text().unwrap().contains("shutting down"));
    let done = events.join().unwrap();
    assert_eq!(done["status"], "done", "{done}");
    let (exit, took) = server.wait_exit(Duration::from_secs(10));
    assert!(exit.success(), "exit status {exit:?}");
    assert!(took < Duration::from_secs(5), "exit took {took:?} after the job finished");
}
