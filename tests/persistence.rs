//! `trirad serve --data-dir DIR` across a `kill -9` of the real binary: uploaded scenes and
//! renders come back with the same bytes and statistics, renders cut off by the stop come back
//! `failed` saying so, the finished-render bounds delete the files of what they drop, and a
//! damaged record is skipped while the service starts.

#![cfg(unix)]

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::server::{client, status, submit, wait_running, Server};
use reqwest::blocking::Client;
use reqwest::StatusCode;
use serde_json::{json, Value};
use trirad::scene::samples;

/// A fresh folder under the system's temporary folder, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let dir = std::env::temp_dir().join(format!("trirad-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn arg(&self) -> &str {
        self.0.to_str().unwrap()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn serve(dir: &TempDir, extra: &[&str]) -> Server {
    let mut args = vec!["--workers", "1", "--data-dir", dir.arg()];
    args.extend_from_slice(extra);
    Server::start(&args)
}

/// Upload the sample scene `sample`, as `key` if given: its `201` body.
fn upload(c: &Client, base: &str, sample: &str, key: Option<&str>) -> Value {
    let mut r = c.post(format!("{base}/v1/scenes")).header("content-type", "model/gltf+json");
    if let Some(key) = key {
        r = r.bearer_auth(key);
    }
    let r = r.body(samples::get(sample).unwrap()).send().unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    r.json().unwrap()
}

fn wait_done(c: &Client, base: &str, id: &str) -> Value {
    let t0 = Instant::now();
    loop {
        let v = status(c, base, id);
        if v["status"] != "queued" && v["status"] != "running" {
            assert_eq!(v["status"], "done", "{v}");
            return v;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "render {id} not done: {v}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn bytes(c: &Client, base: &str, path: &str) -> Vec<u8> {
    let r = c.get(format!("{base}{path}")).send().unwrap();
    assert_eq!(r.status(), StatusCode::OK, "{path}");
    r.bytes().unwrap().to_vec()
}

fn ids(list: &Value, key: &str) -> Vec<String> {
    list[key].as_array().unwrap().iter().map(|v| v["id"].as_str().unwrap().to_string()).collect()
}

fn record_files(dir: &Path, kind: &str) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir.join(kind))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn scenes_and_renders_survive_kill_9_with_the_same_bytes_and_stats() {
    let dir = TempDir::new("persist");
    let c = client();
    let mut first = serve(&dir, &[]);
    let base = first.base.clone();
    let scene_info = upload(&c, &base, "fig9-alpha25", None);
    let scene = scene_info["id"].as_str().unwrap().to_string();
    let done = submit(&c, &base, &json!({"scene": scene, "width": 32, "height": 24, "quality": "draft"}));
    let done_status = wait_done(&c, &base, &done);
    let png = bytes(&c, &base, &format!("/v1/renders/{done}/image.png"));
    let exr = bytes(&c, &base, &format!("/v1/renders/{done}/image.exr"));
    let mesh = bytes(&c, &base, &format!("/v1/renders/{done}/mesh.png"));
    // A second finished render whose mesh picture was never drawn.
    let undrawn =
        submit(&c, &base, &json!({"scene": "cornell", "width": 16, "height": 16, "quality": "draft"}));
    wait_done(&c, &base, &undrawn);
    // Tens of seconds: still running at the kill; one cancelled, one still queued behind it.
    let slow = json!({"scene": "cornell", "width": 512, "height": 512, "quality": "high"});
    let running = submit(&c, &base, &slow);
    wait_running(&c, &base, &running);
    let cancelled = submit(&c, &base, &slow);
    let queued = submit(&c, &base, &slow);
    let r = c.post(format!("{base}/v1/renders/{cancelled}/cancel")).send().unwrap();
    assert_eq!(r.json::<Value>().unwrap()["status"], "cancelled");
    let cancelled_status = status(&c, &base, &cancelled);
    first.kill9();

    let mut second = serve(&dir, &[]);
    let base = second.base.clone();
    let scenes: Value = c.get(format!("{base}/v1/scenes")).send().unwrap().json().unwrap();
    assert!(ids(&scenes, "scenes").contains(&scene), "{scenes}");
    let info: Value = c.get(format!("{base}/v1/scenes/{scene}")).send().unwrap().json().unwrap();
    assert_eq!(info, scene_info, "the scene is imported again from the same bytes");
    let renders: Value = c.get(format!("{base}/v1/renders")).send().unwrap().json().unwrap();
    let listed = ids(&renders, "renders");
    for id in [&done, &undrawn, &running, &cancelled, &queued] {
        assert!(listed.contains(id), "{id} not in {listed:?}");
    }
    // Status (statistics to the last bit), images and the drawn mesh: the same bytes.
    assert_eq!(status(&c, &base, &done), done_status);
    assert_eq!(bytes(&c, &base, &format!("/v1/renders/{done}/image.png")), png);
    assert_eq!(bytes(&c, &base, &format!("/v1/renders/{done}/image.exr")), exr);
    assert_eq!(bytes(&c, &base, &format!("/v1/renders/{done}/mesh.png")), mesh);
    assert_eq!(status(&c, &base, &cancelled), cancelled_status);
    for id in [&running, &queued] {
        let v = status(&c, &base, id);
        assert_eq!(v["status"], "failed", "{v}");
        let error = v["error"].as_str().unwrap();
        assert!(error.contains("service restarted before the render finished"), "{error}");
    }
    // The undrawn mesh is drawn after the restart from the kept request and scene.
    assert_eq!(&bytes(&c, &base, &format!("/v1/renders/{undrawn}/mesh.png"))[..4], b"\x89PNG");
    // New ids continue past the kept ones; the kept scene renders again.
    let other = upload(&c, &base, "fig9-alpha100", None);
    assert_ne!(other["id"], scene_info["id"]);
    // The kept scene's bytes uploaded again are the kept scene.
    let r = c.post(format!("{base}/v1/scenes")).header("content-type", "model/gltf+json");
    let same: Value = r.body(samples::get("fig9-alpha25").unwrap()).send().unwrap().json().unwrap();
    assert_eq!(same["id"], scene_info["id"]);
    let again = submit(&c, &base, &json!({"scene": scene, "width": 8, "height": 8, "quality": "draft"}));
    assert!(![&done, &undrawn, &running, &cancelled, &queued].contains(&&again), "{again}");
    wait_done(&c, &base, &again);
    // A deleted render takes its record with it.
    let gone = submit(&c, &base, &json!({"scene": scene, "width": 8, "height": 8, "quality": "draft"}));
    wait_done(&c, &base, &gone);
    assert!(record_files(&dir.0, "renders").contains(&format!("{gone}.rec")));
    let r = c.delete(format!("{base}/v1/renders/{gone}")).send().unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    assert!(!record_files(&dir.0, "renders").contains(&format!("{gone}.rec")));
    let r = c.delete(format!("{base}/v1/scenes/{scene}")).send().unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    second.kill9();

    // At most two finished renders kept: the oldest records are deleted, and so is the scene's.
    let files_before = record_files(&dir.0, "renders");
    assert_eq!(files_before.len(), 6, "{files_before:?}");
    let third = serve(&dir, &["--max-finished", "2"]);
    let base = third.base.clone();
    let renders: Value = c.get(format!("{base}/v1/renders")).send().unwrap().json().unwrap();
    let listed = ids(&renders, "renders");
    assert_eq!(listed.len(), 2, "{listed:?}");
    assert!(listed.contains(&again), "the newest is kept: {listed:?}");
    assert_eq!(c.get(format!("{base}/v1/renders/{done}")).send().unwrap().status(), StatusCode::NOT_FOUND);
    let mut kept: Vec<String> = listed.iter().map(|id| format!("{id}.rec")).collect();
    kept.sort();
    assert_eq!(record_files(&dir.0, "renders"), kept);
    assert_eq!(c.get(format!("{base}/v1/scenes/{scene}")).send().unwrap().status(), StatusCode::NOT_FOUND);
    assert!(!record_files(&dir.0, "scenes").contains(&format!("{scene}.rec")));
}

#[test]
fn a_damaged_record_is_skipped_with_a_warning_and_the_service_still_starts() {
    let dir = TempDir::new("damaged");
    let c = client();
    let mut first = serve(&dir, &[]);
    let base = first.base.clone();
    let kept = upload(&c, &base, "fig9-alpha25", None)["id"].as_str().unwrap().to_string();
    let garbled = upload(&c, &base, "fig9-alpha100", None)["id"].as_str().unwrap().to_string();
    let render = submit(&c, &base, &json!({"scene": kept, "width": 8, "height": 8, "quality": "draft"}));
    wait_done(&c, &base, &render);
    first.kill9();

    let renders = dir.0.join("renders");
    let scenes = dir.0.join("scenes");
    let record = renders.join(format!("{render}.rec"));
    let whole = std::fs::read(&record).unwrap();
    std::fs::write(&record, &whole[..whole.len() / 2]).unwrap();
    std::fs::write(scenes.join(format!("{garbled}.rec")), b"{\"not\": \"a record\"}").unwrap();
    std::fs::write(scenes.join("scene-7.rec"), [0u8, 1, 2, 3, 255, 254]).unwrap();
    let temp = renders.join("r99-0.rec.tmp-1-0");
    std::fs::write(&temp, &whole[..10]).unwrap();

    let second = serve(&dir, &[]);
    let base = second.base.clone();
    assert_eq!(c.get(format!("{base}/healthz")).send().unwrap().status(), StatusCode::OK);
    let log = second.startup_log.join("\n");
    for file in [format!("{render}.rec"), format!("{garbled}.rec"), "scene-7.rec".into()] {
        assert!(log.contains(&file) && log.contains("skipping"), "no warning names {file}: {log}");
    }
    let list: Value = c.get(format!("{base}/v1/scenes")).send().unwrap().json().unwrap();
    let listed = ids(&list, "scenes");
    assert!(listed.contains(&kept) && !listed.contains(&garbled), "{listed:?}");
    assert_eq!(c.get(format!("{base}/v1/renders/{render}")).send().unwrap().status(), StatusCode::NOT_FOUND);
    assert!(!temp.exists(), "a cut-short write is deleted at start");
    // The damaged records stay for their operator; no new id overwrites one.
    assert!(record.exists() && scenes.join("scene-7.rec").exists());
    assert_eq!(upload(&c, &base, "fig9-alpha500", None)["id"], "scene-8");
    let again = submit(&c, &base, &json!({"scene": kept, "width": 8, "height": 8, "quality": "draft"}));
    wait_done(&c, &base, &again);
}

#[test]
fn what_a_key_uploaded_stays_its_own_after_a_restart() {
    let dir = TempDir::new("owners");
    let keys = dir.0.join("keys");
    std::fs::write(&keys, "# tenants\nkey-one-0123456789\nkey-two-0123456789\n").unwrap();
    let keyed = ["--api-keys-file", keys.to_str().unwrap()];
    let c = client();
    let mut first = serve(&dir, &keyed);
    let scene = upload(&c, &first.base, "fig9-alpha25", Some("key-one-0123456789"))["id"]
        .as_str()
        .unwrap()
        .to_string();
    first.kill9();
    let second = serve(&dir, &keyed);
    let get = |key: &str| {
        c.get(format!("{}/v1/scenes/{scene}", second.base)).bearer_auth(key).send().unwrap().status()
    };
    assert_eq!(get("key-one-0123456789"), StatusCode::OK);
    assert_eq!(get("key-two-0123456789"), StatusCode::NOT_FOUND);
    assert_eq!(get("key-three"), StatusCode::UNAUTHORIZED);
}
