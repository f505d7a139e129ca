//! The service's log as an operator reads it: one line per request (method, path, status, time,
//! the key's id and never the key), one per render outcome, no colour codes off a terminal, and
//! `--log-format json` one JSON object a line.

#![cfg(unix)]

mod common;

use std::time::{Duration, Instant};

use common::server::{client, status, submit, Server};
use serde_json::{json, Value};

/// The log lines until one contains every word of `needles` (or `limit` passes).
fn lines_until(server: &Server, needles: &[&str], limit: Duration) -> Vec<String> {
    let t0 = Instant::now();
    let mut lines = Vec::new();
    loop {
        lines.extend(server.log_lines());
        if lines.iter().any(|l| needles.iter().all(|n| l.contains(n))) {
            return lines;
        }
        assert!(t0.elapsed() < limit, "no line with {needles:?} in:\n{}", lines.join("\n"));
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_done(c: &reqwest::blocking::Client, base: &str, id: &str) {
    let t0 = Instant::now();
    while status(c, base, id)["status"] != "done" {
        assert!(t0.elapsed() < Duration::from_secs(30), "render {id} never finished");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn text_logs_say_each_request_and_each_render_without_colour_codes() {
    let server = Server::start(&["--workers", "1"]);
    let (c, base) = (client(), server.base.clone());
    assert_eq!(c.get(format!("{base}/v1/scenes/nope")).send().unwrap().status(), 404);
    let id = submit(&c, &base, &json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"}));
    wait_done(&c, &base, &id);
    let lines = lines_until(&server, &["render finished", &id], Duration::from_secs(10));
    let all = lines.join("\n");
    assert!(!all.contains('\u{1b}'), "colour codes in a log that is not a terminal:\n{all}");
    assert!(
        lines.iter().any(|l| l.contains("GET") && l.contains("/v1/scenes/nope") && l.contains("status=404")),
        "{all}"
    );
    assert!(lines.iter().any(|l| l.contains("POST") && l.contains("status=202")), "{all}");
}

#[test]
fn json_logs_are_one_object_a_line_and_name_the_key_by_its_id_only() {
    let dir = std::env::temp_dir().join(format!("trirad-logs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let keys = dir.join("keys");
    let key = "a-log-test-key-0123456789";
    std::fs::write(&keys, format!("{key}\n")).unwrap();
    let server = Server::start(&["--log-format", "json", "--api-keys-file", keys.to_str().unwrap()]);
    let (c, base) = (client(), server.base.clone());
    assert_eq!(c.get(format!("{base}/v1/scenes")).send().unwrap().status(), 401);
    assert_eq!(c.get(format!("{base}/v1/scenes")).bearer_auth(key).send().unwrap().status(), 200);
    let lines = lines_until(&server, &["\"status\":200"], Duration::from_secs(10));
    let objects: Vec<Value> = lines
        .iter()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    let requests: Vec<&Value> =
        objects.iter().filter(|o| o["fields"]["message"] == "request").map(|o| &o["fields"]).collect();
    let unauthorized = requests.iter().find(|f| f["status"] == 401).expect("the 401 is logged");
    assert_eq!((unauthorized["method"].as_str(), unauthorized["key"].as_str()), (Some("GET"), Some("-")));
    let ok = requests.iter().find(|f| f["status"] == 200).expect("the 200 is logged");
    let id = ok["key"].as_str().unwrap();
    assert_eq!(id.len(), 8, "{ok}");
    assert!(!lines.join("\n").contains(key), "the key itself is never logged");
    let _ = std::fs::remove_dir_all(&dir);
}
