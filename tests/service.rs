//! The HTTP service over real HTTP on a real port: renders, the hierarchy cache, cancellation,
//! the queue bound, the configured limits, problem+json errors and the OpenAPI description
//! (every answer checked against its schema).

mod openapi;

use std::collections::BTreeMap;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use reqwest::blocking::Client;
use reqwest::StatusCode;
use serde_json::{json, Value};
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::render::{relative_rmse, Image};
use trirad::scene::{load_slice, samples};
use trirad::service::{drain, run, ApiKeys, AppState, Config, Limits};
use trirad::solver::{Quality, Silent};
use trirad::Rgb;

/// Start a service on an ephemeral port on its own runtime thread; returns the base URL.
fn start(config: Config) -> String {
    start_with_state(config).0
}

/// [`start`], also returning the service's state (to drive its shutdown).
fn start_with_state(config: Config) -> (String, AppState) {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let state = AppState::new(config).unwrap();
            tx.send((listener.local_addr().unwrap(), state.clone())).unwrap();
            run(listener, state, std::future::pending()).await.unwrap();
        });
    });
    let (addr, state) = rx.recv().unwrap();
    (format!("http://{addr}"), state)
}

fn spec() -> &'static openapi::Spec {
    static SPEC: OnceLock<openapi::Spec> = OnceLock::new();
    SPEC.get_or_init(openapi::Spec::load)
}

/// Check an answer of `method template` against openapi.yaml (status, content type, headers,
/// JSON schema); returns the status and the JSON body, if any.
fn checked(template: &str, method: &str, r: reqwest::blocking::Response) -> (StatusCode, Option<Value>) {
    let status = r.status();
    let content_type = r.headers().get("content-type").map(|v| v.to_str().unwrap().to_string());
    let headers = r.headers().keys().map(|k| k.as_str().to_string()).collect();
    let body = r.bytes().unwrap();
    let answer = openapi::Answer {
        status: status.as_u16(),
        content_type: content_type.as_deref(),
        headers,
        body: &body,
    };
    let json = spec().check(template, method, &answer).unwrap_or_else(|e| panic!("{e}"));
    (status, json)
}

/// The service most tests share (default limits).
fn shared() -> &'static str {
    static URL: OnceLock<String> = OnceLock::new();
    URL.get_or_init(|| start(Config { workers: 1, ..Config::default() }))
}

fn client() -> Client {
    Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
}

/// `POST /v1/scenes` with the sample scene `name`, as `key` if given.
fn upload_sample(c: &Client, base: &str, name: &str, key: Option<&str>) -> reqwest::blocking::Response {
    let mut r = c.post(format!("{base}/v1/scenes")).header("content-type", "model/gltf+json");
    if let Some(key) = key {
        r = r.bearer_auth(key);
    }
    r.body(samples::get(name).unwrap()).send().unwrap()
}

fn submit(c: &Client, base: &str, body: &Value) -> reqwest::blocking::Response {
    c.post(format!("{base}/v1/renders")).json(body).send().unwrap()
}

/// Submit and return the render id (asserting 202 and the Location header).
fn submit_ok(c: &Client, base: &str, body: &Value) -> String {
    let r = submit(c, base, body);
    assert_eq!(r.status(), StatusCode::ACCEPTED, "{}", r.text().unwrap());
    let loc = r.headers()["location"].to_str().unwrap().to_string();
    let v: Value = r.json().unwrap();
    let id = v["id"].as_str().unwrap().to_string();
    assert_eq!(loc, format!("/v1/renders/{id}"));
    id
}

fn status(c: &Client, base: &str, id: &str) -> Value {
    c.get(format!("{base}/v1/renders/{id}")).send().unwrap().json().unwrap()
}

/// Poll until the job is terminal (or `limit` passes).
fn wait(c: &Client, base: &str, id: &str, limit: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let v = status(c, base, id);
        if ["done", "failed", "cancelled"].contains(&v["status"].as_str().unwrap()) {
            return v;
        }
        assert!(t0.elapsed() < limit, "job {id} not finished after {limit:?}: {v}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Two renders of `body` on a one-worker service: the first once it runs, the second queued
/// behind it.
fn running_and_queued(c: &Client, base: &str, body: &Value) -> (String, String) {
    let running = submit_ok(c, base, body);
    let queued = submit_ok(c, base, body);
    let t0 = Instant::now();
    while status(c, base, &running)["status"] != "running" {
        assert!(t0.elapsed() < Duration::from_secs(20), "the first job never ran");
        std::thread::sleep(Duration::from_millis(10));
    }
    (running, queued)
}

fn exr(c: &Client, base: &str, id: &str) -> Image {
    let r = c.get(format!("{base}/v1/renders/{id}/image.exr")).send().unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "image/x-exr");
    let img = image::load_from_memory(&r.bytes().unwrap()).unwrap().to_rgb32f();
    let pixels: Vec<Rgb> = img.pixels().map(|p| Rgb::new(p[0], p[1], p[2])).collect();
    assert!(pixels.iter().all(|p| p.is_finite()));
    Image { width: img.width(), height: img.height(), pixels }
}

fn assert_problem(r: reqwest::blocking::Response, status: StatusCode, needle: &str) {
    assert_eq!(r.status(), status);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let v: Value = r.json().unwrap();
    assert_eq!(v["status"], status.as_u16());
    let detail = v["detail"].as_str().unwrap();
    assert!(detail.contains(needle), "detail {detail:?} should name {needle:?}");
}

fn healthy(c: &Client, base: &str) {
    assert_eq!(c.get(format!("{base}/healthz")).send().unwrap().status(), StatusCode::OK);
}

#[test]
fn relight_and_new_camera_reuse_the_cached_hierarchy() {
    let (c, base) = (client(), shared());
    // A seed of its own keeps this test's cache key apart from the other tests'.
    let first = submit_ok(
        &c,
        base,
        &json!({"scene": "cornell", "width": 64, "height": 64, "quality": "draft", "solver": {"seed": 7}}),
    );
    let v = wait(&c, base, &first, Duration::from_secs(30));
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["stats"]["cache"], "miss");
    assert_eq!(v["progress"]["fraction"], 1.0);

    let r = c.get(format!("{base}/v1/renders/{first}/image.png")).send().unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    assert!(r.headers().contains_key("cache-control"));
    let png = r.bytes().unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let decoded = image::load_from_memory(&png).unwrap();
    assert_eq!((decoded.width(), decoded.height()), (64, 64));
    let again =
        c.get(format!("{base}/v1/renders/{first}/image.png")).header("if-none-match", &etag).send().unwrap();
    assert_eq!(again.status(), StatusCode::NOT_MODIFIED);
    let mesh = c.get(format!("{base}/v1/renders/{first}/mesh.png")).send().unwrap();
    assert_eq!(mesh.status(), StatusCode::OK);
    assert_eq!(&mesh.bytes().unwrap()[..4], b"\x89PNG");
    let original = exr(&c, base, &first);
    assert_eq!((original.width, original.height), (64, 64));

    // The lamp's material is "light" (scenes/make_scenes.py); GET /v1/scenes/cornell lists it.
    let info: Value = c.get(format!("{base}/v1/scenes/cornell")).send().unwrap().json().unwrap();
    assert_eq!(info["lights"][0]["material"], "light");
    let lit = submit_ok(
        &c,
        base,
        &json!({"scene": "cornell", "width": 64, "height": 64, "quality": "draft", "solver": {"seed": 7},
                "lights": {"light": [20.0, 40.0, 60.0]}}),
    );
    let v = wait(&c, base, &lit, Duration::from_secs(30));
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["stats"]["cache"], "hit");
    assert_eq!(v["stats"]["timings_s"]["refine"], 0.0);
    // The kept view is re-weighed, not shaded again (how much faster that is is measured in the
    // README, not asserted here): the service counts it.
    let metrics = c.get(format!("{base}/metrics")).send().unwrap().text().unwrap();
    let reused = metrics.lines().find(|l| l.starts_with("trirad_views_reused_total ")).unwrap();
    assert_eq!(reused, "trirad_views_reused_total 1", "{metrics}");
    let relit = exr(&c, base, &lit);
    assert!(relative_rmse(&relit, &original) > 0.05, "a new light colour must change the image");

    let scene = load_slice(samples::get("cornell").unwrap()).unwrap();
    let mut params = Quality::Draft.params();
    params.seed = 7;
    let lights = BTreeMap::from([("light".to_string(), Rgb::new(20.0, 40.0, 60.0))]);
    let settings = RenderSettings {
        width: 64,
        height: 64,
        params,
        lights,
        camera: None,
        mesh: false,
        ..RenderSettings::default()
    };
    let fresh = render_scene(&scene, &settings, &Silent).unwrap();
    let rmse = relative_rmse(&relit, &fresh.image);
    // Refinement is radiance-weighted, so the fresh mesh differs a little from the relit one.
    assert!(rmse < 0.01, "relit image against a fresh solve: relative RMSE {rmse}");

    let cam = &scene.camera;
    let pos = cam.position + cam.right() * 0.3;
    let target = pos + cam.forward;
    let moved = submit_ok(
        &c,
        base,
        &json!({"scene": "cornell", "width": 48, "height": 32, "quality": "draft", "solver": {"seed": 7},
                "camera": {"position": pos.to_array(), "target": target.to_array(), "yfov_deg": 40.0}}),
    );
    let v = wait(&c, base, &moved, Duration::from_secs(30));
    assert_eq!(v["stats"]["cache"], "hit", "{v}");
    assert_eq!(v["stats"]["timings_s"]["refine"], 0.0);
    assert_eq!(v["stats"]["timings_s"]["gather"], 0.0);
    let img = exr(&c, base, &moved);
    assert_eq!((img.width, img.height), (48, 32));

    let events = c.get(format!("{base}/v1/renders/{moved}/events")).send().unwrap();
    assert_eq!(events.headers()["content-type"], "text/event-stream");
    let text = events.text().unwrap();
    assert!(text.contains("event: status") && text.contains("\"done\""), "{text}");
    healthy(&c, base);
}

#[test]
fn a_deleted_job_stops_within_seconds_and_is_gone() {
    let base = &start(Config { workers: 1, ..Config::default() });
    let c = client();
    let slow = json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"});
    let (running, queued) = running_and_queued(&c, base, &slow);
    let r = c.get(format!("{base}/v1/renders/{running}/image.png")).send().unwrap();
    assert_problem(r, StatusCode::CONFLICT, "no image yet");
    let t0 = Instant::now();
    for id in [&queued, &running] {
        let (s, v) = checked(
            "/v1/renders/{id}",
            "DELETE",
            c.delete(format!("{base}/v1/renders/{id}")).send().unwrap(),
        );
        assert_eq!((s, v), (StatusCode::NO_CONTENT, None));
        for path in ["", "/image.png", "/image.exr", "/events"] {
            let r = c.get(format!("{base}/v1/renders/{id}{path}")).send().unwrap();
            assert_eq!(r.status(), StatusCode::NOT_FOUND, "{id}{path}");
        }
        let r = c.delete(format!("{base}/v1/renders/{id}")).send().unwrap();
        assert_eq!(r.status(), StatusCode::NOT_FOUND, "a second DELETE of {id}");
    }
    let list: Value = c.get(format!("{base}/v1/renders")).send().unwrap().json().unwrap();
    assert_eq!(list["renders"], json!([]), "{list}");
    // The only worker is free again within seconds: the deleted job stopped.
    let quick =
        submit_ok(&c, base, &json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"}));
    assert_eq!(wait(&c, base, &quick, Duration::from_secs(5))["status"], "done");
    assert!(t0.elapsed() < Duration::from_secs(5), "the deleted job held the worker {:?}", t0.elapsed());
    healthy(&c, base);
}

#[test]
fn post_cancel_stops_a_job_and_keeps_its_record_readable() {
    let base = &start(Config { workers: 1, ..Config::default() });
    let c = client();
    let slow = json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"});
    let (running, queued) = running_and_queued(&c, base, &slow);
    let cancel = |id: &str| {
        checked(
            "/v1/renders/{id}/cancel",
            "POST",
            c.post(format!("{base}/v1/renders/{id}/cancel")).send().unwrap(),
        )
    };
    // A queued job is cancelled at once: the answer already says so.
    let (s, v) = cancel(&queued);
    assert_eq!(s, StatusCode::ACCEPTED);
    assert_eq!(v.unwrap()["status"], "cancelled");
    let t0 = Instant::now();
    assert_eq!(cancel(&running).0, StatusCode::ACCEPTED);
    let v = wait(&c, base, &running, Duration::from_secs(5));
    assert!(t0.elapsed() < Duration::from_secs(3), "cancel took {:?}", t0.elapsed());
    for id in [&running, &queued] {
        // The record stays: GET answers the cancelled status and the reason, the list shows it.
        let (s, v) = get_checked(&c, base, "/v1/renders/{id}", &format!("/v1/renders/{id}"));
        assert_eq!(s, StatusCode::OK);
        let v = v.unwrap();
        assert_eq!(v["status"], "cancelled", "{v}");
        assert_eq!(v["error"], "cancelled by the client", "{v}");
        let list: Value = c.get(format!("{base}/v1/renders")).send().unwrap().json().unwrap();
        assert!(list["renders"].as_array().unwrap().iter().any(|r| r["id"] == id.as_str()), "{list}");
        let r = c.get(format!("{base}/v1/renders/{id}/image.png")).send().unwrap();
        assert_problem(r, StatusCode::CONFLICT, "was cancelled");
    }
    assert_eq!(v["status"], "cancelled");
    // Cancelling a finished job leaves it as it is.
    let quick =
        submit_ok(&c, base, &json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"}));
    assert_eq!(wait(&c, base, &quick, Duration::from_secs(30))["status"], "done");
    let (s, v) = cancel(&quick);
    assert_eq!((s, v.unwrap()["status"].clone()), (StatusCode::ACCEPTED, json!("done")));
    assert_eq!(
        c.get(format!("{base}/v1/renders/{quick}/image.png")).send().unwrap().status(),
        StatusCode::OK
    );
    let (s, _) = cancel("nope");
    assert_eq!(s, StatusCode::NOT_FOUND);
    healthy(&c, base);
}

#[test]
fn bad_input_is_a_problem_naming_it() {
    let (c, base) = (client(), shared());
    let up = |body: &'static str| {
        c.post(format!("{base}/v1/scenes"))
            .header("content-type", "model/gltf+json")
            .body(body)
            .send()
            .unwrap()
    };
    assert_problem(up("{\"asset\": "), StatusCode::BAD_REQUEST, "glTF");
    assert_problem(
        up("{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [1]}"),
        StatusCode::BAD_REQUEST,
        "glTF",
    );
    let r = c
        .post(format!("{base}/v1/scenes"))
        .header("content-type", "model/gltf-binary")
        .body(&b"glTF\x02\0"[..])
        .send();
    assert_problem(r.unwrap(), StatusCode::BAD_REQUEST, "glTF");
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "width": 0, "height": 64})),
        StatusCode::BAD_REQUEST,
        "width",
    );
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "width": 5000, "height": 64})),
        StatusCode::BAD_REQUEST,
        "4096",
    );
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "quality": "ultra"})),
        StatusCode::BAD_REQUEST,
        "ultra",
    );
    assert_problem(
        submit(&c, base, &json!({"scene": "no-such-scene"})),
        StatusCode::UNPROCESSABLE_ENTITY,
        "no-such-scene",
    );
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "solver": {"feps": -1.0}})),
        StatusCode::BAD_REQUEST,
        "feps",
    );
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "lights": {"light": [-1, 0, 0]}})),
        StatusCode::BAD_REQUEST,
        "light",
    );
    // A light the scene does not have: 422, naming it and listing the scene's names.
    let r = submit(&c, base, &json!({"scene": "cornell", "lights": {"lamp": [1, 1, 1]}}));
    let (s, v) = checked("/v1/renders", "POST", r);
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    let detail = v.unwrap()["detail"].as_str().unwrap().to_string();
    assert!(detail.contains("\"lamp\"") && detail.contains("\"light\""), "{detail}");
    // `sky` is a name once the request brings a sky.
    // On a server of its own: the shared one's cache counters are asserted elsewhere.
    let own = &start(Config::default());
    for name in ["sky", "sky_zenith", "sky_horizon"] {
        let sky = json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft",
                         "sky": [0.1, 0.1, 0.1], "lights": {name: [0.2, 0.2, 0.2]}});
        assert_eq!(submit(&c, own, &sky).status(), StatusCode::ACCEPTED, "{name}");
    }
    let r = submit(&c, own, &json!({"scene": "cornell", "lights": {"sky_zenith": [1, 1, 1]}}));
    assert_problem(r, StatusCode::UNPROCESSABLE_ENTITY, "a request's \"sky\" adds");
    assert_problem(submit(&c, base, &json!([1, 2, 3])), StatusCode::BAD_REQUEST, "JSON object");
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "exposure": 1e9})),
        StatusCode::BAD_REQUEST,
        "from -",
    );
    assert_problem(
        submit(
            &c,
            base,
            &json!({"scene": "cornell", "camera": {"position": [0, 0, 0], "target": [0, 0, 0]}}),
        ),
        StatusCode::UNPROCESSABLE_ENTITY,
        "camera",
    );
    let r = c
        .post(format!("{base}/v1/renders"))
        .header("content-type", "application/json")
        .body("{not json")
        .send();
    assert_problem(r.unwrap(), StatusCode::BAD_REQUEST, "invalid render request");
    assert_problem(c.get(format!("{base}/v1/renders/nope")).send().unwrap(), StatusCode::NOT_FOUND, "nope");
    assert_problem(c.get(format!("{base}/v1/scenes/nope")).send().unwrap(), StatusCode::NOT_FOUND, "nope");
    assert_problem(c.get(format!("{base}/no/such/route")).send().unwrap(), StatusCode::NOT_FOUND, "route");
    assert_problem(
        c.put(format!("{base}/healthz")).send().unwrap(),
        StatusCode::METHOD_NOT_ALLOWED,
        "method",
    );
    healthy(&c, base);
}

#[test]
fn a_full_queue_answers_429_and_oversized_bodies_413() {
    let limits = Limits { max_queue: 1, body_bytes: 4096, ..Limits::default() };
    let base = &start(Config { workers: 1, limits, ..Config::default() });
    let c = client();
    let slow = json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"});
    let mut accepted = Vec::new();
    let mut refused = 0;
    for _ in 0..5 {
        let r = submit(&c, base, &slow);
        if r.status() == StatusCode::TOO_MANY_REQUESTS {
            assert!(r.headers().contains_key("retry-after"));
            assert_problem(r, StatusCode::TOO_MANY_REQUESTS, "(1 job waiting");
            refused += 1;
        } else {
            assert_eq!(r.status(), StatusCode::ACCEPTED);
            accepted.push(r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string());
        }
    }
    assert!(refused >= 3 && !accepted.is_empty(), "accepted {accepted:?}, refused {refused}");
    let metrics = c.get(format!("{base}/metrics")).send().unwrap().text().unwrap();
    assert!(metrics.contains("trirad_rejected_total"));
    for id in &accepted {
        c.post(format!("{base}/v1/renders/{id}/cancel")).send().unwrap();
    }
    for id in &accepted {
        assert_eq!(wait(&c, base, id, Duration::from_secs(5))["status"], "cancelled");
    }
    let big = vec![b' '; 8192];
    let r = c
        .post(format!("{base}/v1/scenes"))
        .header("content-type", "model/gltf+json")
        .body(big)
        .send()
        .unwrap();
    // The unread body leaves the connection unusable: the client must not pool it.
    assert_eq!(r.headers()["connection"], "close");
    assert_problem(r, StatusCode::PAYLOAD_TOO_LARGE, "4096 bytes");
    healthy(&c, base);
}

#[test]
fn render_requests_have_their_own_small_body_limit() {
    let limits = Limits { json_body_bytes: 512, ..Limits::default() };
    let base = &start(Config { limits, ..Config::default() });
    let c = client();
    let padded =
        format!(r#"{{"scene": "cornell", "width": 8, "height": 8, "quality": "draft"{}}}"#, " ".repeat(600));
    let r = c
        .post(format!("{base}/v1/renders"))
        .header("content-type", "application/json")
        .body(padded)
        .send()
        .unwrap();
    assert_problem(r, StatusCode::PAYLOAD_TOO_LARGE, "--max-json-kb");
    // A scene upload is under the large limit, not the JSON one.
    let r = upload_sample(&c, base, "fig9-alpha25", None);
    assert_eq!(r.status(), StatusCode::CREATED);
    healthy(&c, base);
}

#[test]
fn a_status_holds_its_request_and_times_and_the_list_pages_newest_first() {
    let base = &start(Config::default());
    let c = client();
    let t0 = std::time::SystemTime::now();
    let bodies: Vec<Value> = (0..3)
        .map(|i| json!({"scene": if i == 1 { "fig9-alpha25" } else { "cornell" }, "width": 8 + i, "height": 8, "quality": "draft"}))
        .collect();
    let ids: Vec<String> = bodies.iter().map(|b| submit_ok(&c, base, b)).collect();
    for (id, body) in ids.iter().zip(&bodies) {
        let v = wait(&c, base, id, Duration::from_secs(30));
        assert_eq!(v["request"], *body, "{v}");
        let time = |k: &str| {
            let s = v[k].as_str().unwrap_or_else(|| panic!("{k} missing in {v}"));
            humantime::parse_rfc3339(s).unwrap_or_else(|e| panic!("{k} = {s}: {e}"))
        };
        let (created, started, finished) = (time("created"), time("started"), time("finished"));
        assert!(t0 <= created + Duration::from_millis(1) && created <= started && started <= finished, "{v}");
    }
    let page = |q: &str| -> Value {
        let (s, v) = get_checked(&c, base, "/v1/renders", &format!("/v1/renders{q}"));
        assert_eq!(s, StatusCode::OK, "{q}");
        v.unwrap()
    };
    let listed = |v: &Value| -> Vec<String> {
        v["renders"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap().to_string()).collect()
    };
    let first = page("?limit=2");
    assert_eq!(listed(&first), vec![ids[2].clone(), ids[1].clone()], "{first}");
    let cursor = first["next"].as_str().unwrap().to_string();
    let second = page(&format!("?limit=2&cursor={cursor}"));
    assert_eq!(listed(&second), vec![ids[0].clone()], "{second}");
    assert_eq!(second["next"], Value::Null);
    assert_eq!(listed(&page("?scene=fig9-alpha25")), vec![ids[1].clone()]);
    assert_eq!(listed(&page("?status=done")).len(), 3);
    assert!(listed(&page("?status=running")).is_empty());
    for q in ["?limit=0", "?limit=x", "?cursor=zzz", "?status=ok", "?colour=red"] {
        let (s, _) = get_checked(&c, base, "/v1/renders", &format!("/v1/renders{q}"));
        assert_eq!(s, StatusCode::BAD_REQUEST, "{q}");
    }
}

#[test]
fn progress_over_events_covers_the_whole_job_and_never_goes_back() {
    let base = &start(Config { workers: 1, ..Config::default() });
    let c = client();
    let slow = json!({"scene": "cube-slabs", "width": 64, "height": 64, "quality": "draft"});
    let first = submit_ok(&c, base, &slow);
    let second =
        submit_ok(&c, base, &json!({"scene": "cornell", "width": 64, "height": 64, "quality": "normal"}));
    // Queued behind the first: its phase says so.
    let v = status(&c, base, &second);
    assert_eq!(
        (v["status"].as_str(), v["progress"]["phase"].as_str()),
        (Some("queued"), Some("queued")),
        "{v}"
    );
    wait(&c, base, &first, Duration::from_secs(60));
    let text = c.get(format!("{base}/v1/renders/{second}/events")).send().unwrap().text().unwrap();
    let views: Vec<Value> = text
        .lines()
        .filter_map(|l| l.strip_prefix("data:"))
        .map(|d| serde_json::from_str(d.trim()).unwrap())
        .collect();
    assert!(views.len() >= 3, "{text}");
    let fractions: Vec<f64> = views.iter().map(|v| v["progress"]["fraction"].as_f64().unwrap()).collect();
    assert!(fractions.windows(2).all(|w| w[1] >= w[0]), "{fractions:?}");
    let last = views.last().unwrap();
    assert_eq!((last["status"].as_str(), last["progress"]["fraction"].as_f64()), (Some("done"), Some(1.0)));
    let passes: Vec<u64> = views.iter().filter_map(|v| v["progress"]["pass"].as_u64()).collect();
    assert!(passes.windows(2).all(|w| w[1] >= w[0]), "{passes:?}");
}

#[test]
fn uploads_are_named_deduplicated_and_samples_are_read_only() {
    let base = &start(Config::default());
    let c = client();
    let up = |q: &str| {
        let r = c
            .post(format!("{base}/v1/scenes{q}"))
            .header("content-type", "model/gltf+json")
            .body(samples::get("fig9-alpha25").unwrap())
            .send()
            .unwrap();
        checked("/v1/scenes", "POST", r)
    };
    let (s, v) = up("");
    assert_eq!(s, StatusCode::CREATED);
    let id = v.unwrap()["id"].as_str().unwrap().to_string();
    let (s, v) = up("");
    assert_eq!((s, v.unwrap()["id"].as_str().map(str::to_string)), (StatusCode::OK, Some(id.clone())));
    let (s, v) = up("?name=my-room");
    assert_eq!((s, v.unwrap()["id"].clone()), (StatusCode::CREATED, json!("my-room")));
    assert_eq!(up("?name=my-room").0, StatusCode::OK);
    let r = c.post(format!("{base}/v1/scenes?name=my-room")).header("content-type", "model/gltf+json");
    let (s, _) = checked("/v1/scenes", "POST", r.body(samples::get("cornell").unwrap()).send().unwrap());
    assert_eq!(s, StatusCode::CONFLICT, "the name is taken by other content");
    assert_eq!(up("?name=..%2Fetc").0, StatusCode::BAD_REQUEST);
    assert_eq!(up("?name=cornell").0, StatusCode::CONFLICT, "a sample's name");
    let list: Value = c.get(format!("{base}/v1/scenes")).send().unwrap().json().unwrap();
    let uploads = list["scenes"].as_array().unwrap().iter().filter(|s| s["sample"] == false).count();
    assert_eq!(uploads, 2, "{list}");
    for sample in ["cornell", "fig6-oriented"] {
        let (s, _) = checked(
            "/v1/scenes/{id}",
            "DELETE",
            c.delete(format!("{base}/v1/scenes/{sample}")).send().unwrap(),
        );
        assert_eq!(s, StatusCode::FORBIDDEN, "{sample}");
        assert_eq!(c.get(format!("{base}/v1/scenes/{sample}")).send().unwrap().status(), StatusCode::OK);
    }
    assert_eq!(
        c.delete(format!("{base}/v1/scenes/my-room")).send().unwrap().status(),
        StatusCode::NO_CONTENT
    );
}

#[test]
fn thirty_two_concurrent_clients_all_get_their_image() {
    let base = shared();
    let handles: Vec<_> = (0..32)
        .map(|_| {
            std::thread::spawn(move || {
                let c = client();
                let body = json!({"scene": "cornell", "width": 32, "height": 32, "quality": "draft", "solver": {"seed": 11}});
                let id = submit_ok(&c, base, &body);
                let v = wait(&c, base, &id, Duration::from_secs(40));
                assert_eq!(v["status"], "done", "{v}");
                let png = c.get(format!("{base}/v1/renders/{id}/image.png")).send().unwrap().bytes().unwrap();
                assert_eq!(&png[..4], b"\x89PNG");
                v["stats"]["cache"].as_str().unwrap().to_string()
            })
        })
        .collect();
    let caches: Vec<String> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    assert_eq!(caches.len(), 32);
    assert_eq!(caches.iter().filter(|c| *c == "miss").count(), 1, "one refinement for one key: {caches:?}");
    let metrics = client().get(format!("{base}/metrics")).send().unwrap().text().unwrap();
    for name in [
        "trirad_jobs{state=\"done\"}",
        "trirad_queue_length",
        "trirad_solve_seconds_count",
        "trirad_cache_hits_total",
        "trirad_cache_misses_total",
        "trirad_cache_bytes",
        "trirad_cache_evictions_total",
    ] {
        assert!(metrics.contains(name), "metrics lack {name}");
    }
}

#[test]
fn scenes_can_be_uploaded_listed_and_deleted() {
    let (c, base) = (client(), shared());
    let r = upload_sample(&c, base, "fig9-alpha25", None);
    assert_eq!(r.status(), StatusCode::CREATED);
    let loc = r.headers()["location"].to_str().unwrap().to_string();
    let v: Value = r.json().unwrap();
    let id = v["id"].as_str().unwrap();
    assert_eq!(loc, format!("/v1/scenes/{id}"));
    assert!(v["input_patches"].as_u64().unwrap() > 0);
    let list: Value = c.get(format!("{base}/v1/scenes")).send().unwrap().json().unwrap();
    let ids: Vec<&str> =
        list["scenes"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap()).collect();
    assert!(ids.contains(&id) && ids.contains(&"cornell"), "{ids:?}");
    assert_eq!(c.delete(format!("{base}{loc}")).send().unwrap().status(), StatusCode::NO_CONTENT);
    assert_eq!(c.get(format!("{base}{loc}")).send().unwrap().status(), StatusCode::NOT_FOUND);
}

#[test]
fn a_scene_a_queued_or_running_render_uses_cannot_be_deleted() {
    let base = &start(Config { workers: 1, ..Config::default() });
    let c = client();
    let r = upload_sample(&c, base, "cornell", None);
    assert_eq!(r.status(), StatusCode::CREATED);
    let scene = r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string();
    let quick = submit_ok(&c, base, &json!({"scene": scene, "width": 8, "height": 8, "quality": "draft"}));
    assert_eq!(wait(&c, base, &quick, Duration::from_secs(30))["status"], "done");
    // Tens of seconds: it runs until cancelled.
    let slow = json!({"scene": scene, "width": 512, "height": 512, "quality": "high"});
    let running = submit_ok(&c, base, &slow);
    let queued = submit_ok(&c, base, &slow);
    let delete = || {
        checked("/v1/scenes/{id}", "DELETE", c.delete(format!("{base}/v1/scenes/{scene}")).send().unwrap())
    };
    let (s, problem) = delete();
    assert_eq!(s, StatusCode::CONFLICT);
    let detail = problem.unwrap()["detail"].as_str().unwrap().to_string();
    assert!(detail.contains(&running) && detail.contains(&queued), "{detail}");
    assert!(!detail.contains(&quick), "a finished render does not hold the scene: {detail}");
    assert_eq!(c.get(format!("{base}/v1/scenes/{scene}")).send().unwrap().status(), StatusCode::OK);
    // The queued one cancelled first (so it never runs and loads the machine): the running one
    // alone still holds the scene.
    c.post(format!("{base}/v1/renders/{queued}/cancel")).send().unwrap();
    assert_eq!(status(&c, base, &queued)["status"], "cancelled");
    let (s, problem) = delete();
    assert_eq!(s, StatusCode::CONFLICT);
    let detail = problem.unwrap()["detail"].as_str().unwrap().to_string();
    assert!(detail.contains(&running) && !detail.contains(&queued), "{detail}");
    c.post(format!("{base}/v1/renders/{running}/cancel")).send().unwrap();
    assert_eq!(wait(&c, base, &running, Duration::from_secs(5))["status"], "cancelled");
    assert_eq!(delete().0, StatusCode::NO_CONTENT);
    assert_eq!(delete().0, StatusCode::NOT_FOUND);
    // The finished render keeps its copy and its images.
    assert_eq!(
        c.get(format!("{base}/v1/renders/{quick}/image.png")).send().unwrap().status(),
        StatusCode::OK
    );
    assert_problem(submit(&c, base, &slow), StatusCode::UNPROCESSABLE_ENTITY, &scene);
}

#[test]
fn every_documented_route_answers_a_documented_status() {
    let (c, base) = (client(), shared());
    let served = c.get(format!("{base}/openapi.yaml")).send().unwrap().text().unwrap();
    assert_eq!(served, trirad::service::OPENAPI_YAML);
    let routes = spec().operations();
    assert!(routes.len() >= 13, "{routes:?}");
    let render =
        submit_ok(&c, base, &json!({"scene": "cornell", "width": 16, "height": 16, "quality": "draft"}));
    wait(&c, base, &render, Duration::from_secs(30));
    for (path, method) in routes {
        let url = format!(
            "{base}{}",
            path.replace("{id}", if path.starts_with("/v1/scenes") { "nope" } else { &render })
        );
        let r = match method.as_str() {
            "GET" => c.get(&url).send().unwrap(),
            "POST" => c.post(&url).header("content-type", "application/json").body("{}").send().unwrap(),
            // Deleting the shared render or a sample scene would disturb other tests.
            "DELETE" => c.delete(url.replace(&render, "nope")).send().unwrap(),
            m => panic!("{m} {path}: a method this test does not drive"),
        };
        // Status, content type, headers and body, against the description.
        checked(&path, &method, r);
    }
}

#[test]
fn finished_jobs_beyond_the_count_bound_expire_oldest_first() {
    let limits = Limits { max_finished: 1, ..Limits::default() };
    let base = &start(Config { workers: 1, limits, ..Config::default() });
    let c = client();
    let body = json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"});
    let a = submit_ok(&c, base, &body);
    wait(&c, base, &a, Duration::from_secs(30));
    let b = submit_ok(&c, base, &body);
    wait(&c, base, &b, Duration::from_secs(30));
    let _ = submit_ok(&c, base, &body);
    assert_eq!(c.get(format!("{base}/v1/renders/{a}")).send().unwrap().status(), StatusCode::NOT_FOUND);
    assert_eq!(c.get(format!("{base}/v1/renders/{b}")).send().unwrap().status(), StatusCode::OK);
}

/// One GET, checked against the description.
fn get_checked(c: &Client, base: &str, template: &str, path: &str) -> (StatusCode, Option<Value>) {
    checked(template, "GET", c.get(format!("{base}{path}")).send().unwrap())
}

#[test]
fn every_answer_validates_against_its_schema_in_openapi_yaml() {
    let limits = Limits { max_queue: 1, body_bytes: 64 << 10, ..Limits::default() };
    let config = Config { workers: 1, limits, shutdown_grace: Duration::ZERO, ..Config::default() };
    let (base, state) = start_with_state(config);
    let (c, base) = (client(), base.as_str());
    let ok = StatusCode::OK;
    assert_eq!(get_checked(&c, base, "/healthz", "/healthz").0, ok);
    assert_eq!(get_checked(&c, base, "/metrics", "/metrics").0, ok);
    assert_eq!(get_checked(&c, base, "/openapi.yaml", "/openapi.yaml").0, ok);
    let (s, list) = get_checked(&c, base, "/v1/scenes", "/v1/scenes");
    assert_eq!(s, ok);
    assert!(list.unwrap()["scenes"].as_array().unwrap().len() >= 8);
    let (s, cornell) = get_checked(&c, base, "/v1/scenes/{id}", "/v1/scenes/cornell");
    assert_eq!((s, cornell.unwrap()["input_patches"].as_u64()), (ok, Some(16)));
    assert_eq!(get_checked(&c, base, "/v1/scenes/{id}", "/v1/scenes/nope").0, StatusCode::NOT_FOUND);

    let upload = |ctype: &str, body: Vec<u8>| {
        let r = c.post(format!("{base}/v1/scenes")).header("content-type", ctype).body(body).send().unwrap();
        checked("/v1/scenes", "POST", r)
    };
    let gltf = samples::get("fig9-alpha25").unwrap().to_vec();
    let (s, scene) = upload("model/gltf+json", gltf.clone());
    assert_eq!(s, StatusCode::CREATED);
    let uploaded = scene.unwrap()["id"].as_str().unwrap().to_string();
    assert_eq!(upload("model/gltf+json", b"{\"asset\": ".to_vec()).0, StatusCode::BAD_REQUEST);
    let (s, problem) = upload("text/plain", gltf);
    assert_eq!(s, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let detail = problem.unwrap()["detail"].as_str().unwrap().to_string();
    assert!(detail.contains("application/octet-stream"), "every accepted type is named: {detail}");
    assert_eq!(upload("model/gltf+json", vec![b' '; 128 << 10]).0, StatusCode::PAYLOAD_TOO_LARGE);
    let delete = |path: &str, template: &str| {
        checked(template, "DELETE", c.delete(format!("{base}{path}")).send().unwrap())
    };
    assert_eq!(delete(&format!("/v1/scenes/{uploaded}"), "/v1/scenes/{id}").0, StatusCode::NO_CONTENT);
    assert_eq!(delete(&format!("/v1/scenes/{uploaded}"), "/v1/scenes/{id}").0, StatusCode::NOT_FOUND);

    let post = |body: &Value| checked("/v1/renders", "POST", submit(&c, base, body));
    let (s, queued) = post(&json!({"scene": "cornell", "width": 16, "height": 16, "quality": "draft"}));
    assert_eq!(s, StatusCode::ACCEPTED);
    let id = queued.unwrap()["id"].as_str().unwrap().to_string();
    assert_eq!(post(&json!({"scene": "cornell", "width": 0})).0, StatusCode::BAD_REQUEST);
    assert_eq!(post(&json!({"scene": "nope"})).0, StatusCode::UNPROCESSABLE_ENTITY);
    let r =
        c.post(format!("{base}/v1/renders")).header("content-type", "text/plain").body("{}").send().unwrap();
    assert_eq!(checked("/v1/renders", "POST", r).0, StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let mut seen = Vec::new();
    loop {
        let (s, v) = get_checked(&c, base, "/v1/renders/{id}", &format!("/v1/renders/{id}"));
        assert_eq!(s, ok);
        let v = v.unwrap();
        let status = v["status"].as_str().unwrap().to_string();
        if !seen.contains(&status) {
            seen.push(status.clone());
        }
        if status == "done" {
            assert!(v["stats"]["elements"].as_u64().unwrap() > 0);
            break;
        }
        assert!(["queued", "running"].contains(&status.as_str()), "{v}");
        std::thread::sleep(Duration::from_millis(5));
    }
    let images = ["/v1/renders/{id}/image.png", "/v1/renders/{id}/image.exr", "/v1/renders/{id}/mesh.png"];
    for template in images {
        let path = template.replace("{id}", &id);
        let r = c.get(format!("{base}{path}")).send().unwrap();
        let etag = r.headers()["etag"].to_str().unwrap().to_string();
        assert_eq!(checked(template, "GET", r).0, ok);
        let r = c.get(format!("{base}{path}")).header("if-none-match", etag).send().unwrap();
        assert_eq!(checked(template, "GET", r).0, StatusCode::NOT_MODIFIED);
        assert_eq!(
            get_checked(&c, base, template, &template.replace("{id}", "nope")).0,
            StatusCode::NOT_FOUND
        );
    }
    let events = c.get(format!("{base}/v1/renders/{id}/events")).send().unwrap();
    let text = events.text().unwrap();
    let data: Vec<&str> = text.lines().filter_map(|l| l.strip_prefix("data:")).collect();
    assert!(!data.is_empty(), "{text}");
    for d in data {
        spec().validate_component("RenderStatus", &serde_json::from_str(d.trim()).unwrap()).unwrap();
    }
    let r = c.get(format!("{base}/v1/renders/{id}/events")).send().unwrap();
    assert_eq!(checked("/v1/renders/{id}/events", "GET", r).0, ok);
    assert_eq!(
        get_checked(&c, base, "/v1/renders/{id}/events", "/v1/renders/nope/events").0,
        StatusCode::NOT_FOUND
    );

    // A slow job, a second one waiting, a third refused: 409 for images, 429, then cancel both.
    let slow = json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"});
    let (s, v) = post(&slow);
    assert_eq!(s, StatusCode::ACCEPTED);
    let running = v.unwrap()["id"].as_str().unwrap().to_string();
    let mut waiting = None;
    let mut refused = false;
    for _ in 0..4 {
        let (s, v) = post(&slow);
        match s {
            StatusCode::ACCEPTED => waiting = Some(v.unwrap()["id"].as_str().unwrap().to_string()),
            StatusCode::TOO_MANY_REQUESTS => refused = true,
            s => panic!("unexpected {s}"),
        }
    }
    assert!(refused, "a queue of one must refuse");
    let r = c.get(format!("{base}/v1/renders/{running}/image.png")).send().unwrap();
    assert_eq!(checked("/v1/renders/{id}/image.png", "GET", r).0, StatusCode::CONFLICT);
    let (s, list) = get_checked(&c, base, "/v1/renders", "/v1/renders");
    assert_eq!(s, ok);
    assert!(list.unwrap()["renders"].as_array().unwrap().len() >= 2);
    for job in std::iter::once(&running).chain(&waiting) {
        let r = c.post(format!("{base}/v1/renders/{job}/cancel")).send().unwrap();
        assert_eq!(checked("/v1/renders/{id}/cancel", "POST", r).0, StatusCode::ACCEPTED);
        let v = wait(&c, base, job, Duration::from_secs(5));
        assert_eq!(v["status"], "cancelled");
        spec().validate_component("RenderStatus", &v).unwrap();
    }
    assert_eq!(delete(&format!("/v1/renders/{running}"), "/v1/renders/{id}").0, StatusCode::NO_CONTENT);
    assert_eq!(delete("/v1/renders/nope", "/v1/renders/{id}").0, StatusCode::NOT_FOUND);
    assert_eq!(get_checked(&c, base, "/v1/renders/{id}", "/v1/renders/nope").0, StatusCode::NOT_FOUND);

    // After the drain of a shutdown, new renders are refused with 503 and Retry-After.
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap().block_on(drain(&state));
    let r = submit(&c, base, &json!({"scene": "cornell"}));
    assert!(r.headers().contains_key("retry-after"));
    assert_eq!(checked("/v1/renders", "POST", r).0, StatusCode::SERVICE_UNAVAILABLE);
    healthy(&c, base);
}

#[test]
fn a_job_over_its_time_limit_fails_naming_the_limit() {
    let limits = Limits { job_timeout: Duration::from_millis(300), ..Limits::default() };
    let base = &start(Config { workers: 1, limits, ..Config::default() });
    let c = client();
    let t0 = Instant::now();
    let id =
        submit_ok(&c, base, &json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"}));
    let v = wait(&c, base, &id, Duration::from_secs(10));
    assert!(t0.elapsed() < Duration::from_secs(3), "a 0.3 s limit took {:?}", t0.elapsed());
    spec().validate_component("RenderStatus", &v).unwrap();
    assert_eq!(v["status"], "failed", "{v}");
    let error = v["error"].as_str().unwrap();
    assert!(error.contains("time limit of 0.3 s") && error.contains("--job-timeout-s"), "{error}");
    // The worker is free again: a quick job still finishes.
    let quick =
        submit_ok(&c, base, &json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"}));
    assert_eq!(wait(&c, base, &quick, Duration::from_secs(10))["status"], "done");
}

#[test]
fn element_triple_and_scene_size_limits_are_enforced_and_named() {
    // The Cornell box has 16 input quads: 16 elements allow no split at all.
    let limits = Limits { max_elements: 16, scene_patches: 8, ..Limits::default() };
    let base = &start(Config { workers: 1, limits, ..Config::default() });
    let c = client();
    let id = submit_ok(&c, base, &json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"}));
    let v = wait(&c, base, &id, Duration::from_secs(30));
    spec().validate_component("RenderStatus", &v).unwrap();
    assert_eq!(v["status"], "failed", "{v}");
    let error = v["error"].as_str().unwrap();
    assert!(error.contains("limit of 16 elements") && error.contains("--max-elements"), "{error}");

    let r = upload_sample(&c, base, "cornell", None);
    assert_problem(r, StatusCode::PAYLOAD_TOO_LARGE, "16 input patches, over the limit of 8");
    let small = upload_sample(&c, base, "fig9-alpha25", None);
    assert_eq!(small.status(), StatusCode::CREATED, "a scene under the limit is taken");

    // A job past a per-job limit fails with a reason naming the limit and its flag.
    let per_job = [
        (Limits { max_triples: 10, ..Limits::default() }, "draft", ["limit of 10", "--max-triples"]),
        (
            Limits { max_job_memory_mb: 1, ..Limits::default() },
            "normal",
            ["limit of 1 MB", "--max-job-memory-mb"],
        ),
    ];
    for (limits, quality, needles) in per_job {
        let base = &start(Config { workers: 1, limits, ..Config::default() });
        let id =
            submit_ok(&c, base, &json!({"scene": "cornell", "width": 8, "height": 8, "quality": quality}));
        let v = wait(&c, base, &id, Duration::from_secs(30));
        assert_eq!(v["status"], "failed", "{v}");
        let error = v["error"].as_str().unwrap();
        assert!(needles.iter().all(|n| error.contains(n)), "{error}");
        healthy(&c, base);
    }
}

#[test]
fn the_mesh_picture_is_drawn_on_first_request_only() {
    // No cache at all: the mesh must be drawn after the hierarchy is gone, by solving again.
    for cache_mb in [512, 0] {
        let base = &start(Config { workers: 1, cache_mb, ..Config::default() });
        let c = client();
        let drawn = || {
            let m = c.get(format!("{base}/metrics")).send().unwrap().text().unwrap();
            let line = m.lines().find(|l| l.starts_with("trirad_mesh_pictures_total ")).unwrap().to_string();
            line.split(' ').nth(1).unwrap().parse::<u64>().unwrap()
        };
        let id = submit_ok(
            &c,
            base,
            &json!({"scene": "fig9-alpha25", "width": 48, "height": 48, "quality": "draft"}),
        );
        assert_eq!(wait(&c, base, &id, Duration::from_secs(30))["status"], "done");
        assert_eq!(drawn(), 0, "a finished job has not drawn its mesh");
        let png = c.get(format!("{base}/v1/renders/{id}/image.png")).send().unwrap().bytes().unwrap();
        let mesh = |c: &Client| c.get(format!("{base}/v1/renders/{id}/mesh.png")).send().unwrap();
        let first = mesh(&c);
        assert_eq!(first.status(), StatusCode::OK, "cache {cache_mb} MB");
        let first = first.bytes().unwrap();
        assert_eq!(drawn(), 1);
        let second = mesh(&c).bytes().unwrap();
        assert_eq!(first, second, "the drawn picture is kept");
        assert_eq!(drawn(), 1, "and not drawn again");
        let image = image::load_from_memory(&png).unwrap().to_rgb8();
        let lines = image::load_from_memory(&first).unwrap().to_rgb8();
        assert_eq!(image.dimensions(), lines.dimensions());
        let white =
            lines.pixels().zip(image.pixels()).filter(|(m, i)| m.0 == [255, 255, 255] && m != i).count();
        assert!(white > 20, "the mesh draws white edges over the image: {white} pixels");
    }
}

#[test]
fn the_schema_check_rejects_answers_the_description_does_not_allow() {
    let spec = spec();
    let done = json!({"id": "r1", "scene": "cornell", "status": "done",
                      "progress": {"phase": "image", "fraction": 1.0}, "stats": null, "error": null,
                      "request": {"scene": "cornell"}, "created": "2026-12-23T10:00:00.000Z",
                      "started": "2026-12-23T10:00:00.100Z", "finished": "2026-12-23T10:00:01.000Z"});
    spec.validate_component("RenderStatus", &done).unwrap();
    let mut bad = done.clone();
    bad["status"] = json!("finished");
    assert!(spec.validate_component("RenderStatus", &bad).is_err(), "an unknown state");
    let mut bad = done.clone();
    bad["stats"] = json!({"elements": 3});
    assert!(spec.validate_component("RenderStatus", &bad).is_err(), "stats missing their keys");
    let answer = |status, ctype, body: &'static [u8]| openapi::Answer {
        status,
        content_type: ctype,
        headers: vec!["content-type".into()],
        body,
    };
    let teapot = answer(418, Some("application/problem+json"), b"{}");
    assert!(spec.check("/healthz", "GET", &teapot).is_err(), "an undocumented status");
    let html = answer(200, Some("text/html"), b"<p>ok</p>");
    assert!(spec.check("/healthz", "GET", &html).is_err(), "an undocumented content type");
    let wrong = answer(200, Some("application/json"), b"{\"status\": \"fine\"}");
    assert!(spec.check("/healthz", "GET", &wrong).is_err(), "a body off its schema");
    let no_location = answer(202, Some("application/json"), b"{}");
    assert!(spec.check("/v1/renders", "POST", &no_location).is_err(), "a documented header missing");
    let right = answer(200, Some("application/json"), b"{\"status\": \"ok\"}");
    assert_eq!(spec.check("/healthz", "GET", &right).unwrap(), Some(json!({"status": "ok"})));
}

/// What schemathesis found against openapi.yaml (README, "The service"), pinned.
#[test]
fn requests_are_read_as_json_schema_reads_them() {
    let (c, base) = (client(), shared());
    // JSON Schema counts 16.0 as an integer: it was a 400 "invalid type: floating point".
    let id = submit_ok(
        &c,
        base,
        &json!({"scene": "cornell", "width": 16.0, "height": 8, "quality": "draft",
                                         "solver": {"seed": 3.0, "max_iterations": 50.0}}),
    );
    assert_eq!(wait(&c, base, &id, Duration::from_secs(30))["status"], "done");
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "width": 16.5})),
        StatusCode::BAD_REQUEST,
        "not an integer",
    );
    // The description allows no null: `"camera": null` was taken as no camera.
    for field in ["camera", "quality", "solver"] {
        let mut body = json!({"scene": "cornell"});
        body[field] = Value::Null;
        assert_problem(submit(&c, base, &body), StatusCode::BAD_REQUEST, "invalid render request");
    }
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "solver": {"feps": null}})),
        StatusCode::BAD_REQUEST,
        "invalid render request",
    );
    // A bound is checked before rounding to f32: 1e12 (1+1e-15) was rounded into range.
    assert_problem(
        submit(
            &c,
            base,
            &json!({"scene": "cornell",
                                 "camera": {"position": [0, 0, 5], "target": [1.000000000000001e12, 0, 0]}}),
        ),
        StatusCode::BAD_REQUEST,
        "camera.target",
    );
    // 5e-324 is above the old exclusiveMinimum 0 but is 0 as f32: the bound now says so.
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "solver": {"seps": 5e-324}})),
        StatusCode::BAD_REQUEST,
        "solver.seps",
    );
    // Radiance past f32 was a serde "number out of range"; now a problem naming the light.
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "lights": {"light": [1.7e308, 0, 0]}})),
        StatusCode::BAD_REQUEST,
        "light \"light\"",
    );
    // At 4e29 the camera's distance overflowed f32 and it was taken for a degenerate one
    // ("target must differ"); such coordinates are now past the documented bound, and a camera
    // far away within it renders.
    assert_problem(
        submit(
            &c,
            base,
            &json!({"scene": "cornell",
                                 "camera": {"position": [-3.76e29, 0, 3.9e29], "target": [0, 0, -6.2e29]}}),
        ),
        StatusCode::BAD_REQUEST,
        "camera.position coordinates must be from",
    );
    let far = json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft",
                     "camera": {"position": [-9e11, 5e11, 9e11], "target": [0.5, 0.5, 0.5]}});
    let id = submit_ok(&c, base, &far);
    let v = wait(&c, base, &id, Duration::from_secs(30));
    assert_eq!(v["status"], "done", "{v}");
    spec().validate_component("RenderStatus", &v).unwrap();
    healthy(&c, base);
}

#[test]
fn a_sky_is_part_of_the_hierarchy_and_its_colour_re_lights_from_the_cache() {
    let (c, base) = (client(), shared());
    let body = |sky: Value, size: u32| {
        json!({"scene": "fig9-alpha25", "width": size, "height": size, "quality": "draft",
               "solver": {"seed": 11}, "sky": sky})
    };
    let blue = submit_ok(&c, base, &body(json!({"zenith": [0.2, 0.3, 0.6], "horizon": [0.5, 0.5, 0.5]}), 32));
    let v = wait(&c, base, &blue, Duration::from_secs(30));
    assert_eq!(v["status"], "done", "{v}");
    assert_eq!(v["stats"]["cache"], "miss");
    // Another colour of the same sky: the same hierarchy, re-gathered (a new size, so the view
    // is computed afresh rather than re-weighed).
    let red = submit_ok(&c, base, &body(json!([0.8, 0.2, 0.1]), 24));
    let v = wait(&c, base, &red, Duration::from_secs(30));
    assert_eq!(v["stats"]["cache"], "hit", "{v}");
    assert_eq!(v["stats"]["timings_s"]["refine"], 0.0);
    let (a, b) = (exr(&c, base, &blue), exr(&c, base, &red));
    assert!(
        b.pixels[0].r > b.pixels[0].b && a.pixels[0].b > a.pixels[0].r,
        "the sky behind the square shows"
    );
    // No sky is another hierarchy: refinement weighed the sky's light.
    let none = submit_ok(
        &c,
        base,
        &json!({"scene": "fig9-alpha25", "width": 24, "height": 24, "quality": "draft", "solver": {"seed": 11}}),
    );
    assert_eq!(wait(&c, base, &none, Duration::from_secs(30))["stats"]["cache"], "miss");
    // A bad sky is a 400 naming it.
    let r = c.post(format!("{base}/v1/renders")).json(&body(json!([1.0, -1.0, 0.0]), 24)).send().unwrap();
    assert_problem(r, StatusCode::BAD_REQUEST, "sky");
}

const KEY_A: &str = "key-alpha-0123456789";
const KEY_B: &str = "key-beta-9876543210";

/// A service with two API keys, the second given in the keys file by its SHA-256.
fn keyed() -> &'static str {
    static URL: OnceLock<String> = OnceLock::new();
    URL.get_or_init(|| {
        use sha2::Digest;
        let hashed: String = sha2::Sha256::digest(KEY_B).iter().map(|b| format!("{b:02x}")).collect();
        let file = format!("# two tenants\n{KEY_A}\n\n  sha256:{hashed}  \n");
        start(Config { workers: 1, api_keys: Some(ApiKeys::parse(&file).unwrap()), ..Config::default() })
    })
}

#[test]
fn with_api_keys_every_route_but_healthz_answers_401_without_a_valid_key() {
    let (c, base) = (client(), keyed());
    healthy(&c, base);
    for (path, method) in spec().operations() {
        if path == "/healthz" {
            continue;
        }
        let url = format!("{base}{}", path.replace("{id}", "cornell"));
        let request = |auth: Option<(&str, &str)>| {
            let mut r = match method.as_str() {
                "GET" => c.get(&url),
                "POST" => c.post(&url).header("content-type", "application/json").body("{}"),
                "DELETE" => c.delete(&url),
                m => panic!("{m} {path}: a method this test does not drive"),
            };
            if let Some((name, value)) = auth {
                r = r.header(name, value);
            }
            r.send().unwrap()
        };
        let wrong = format!("Bearer {KEY_A}x");
        for auth in [None, Some(("authorization", wrong.as_str())), Some(("x-api-key", "key-alpha"))] {
            let r = request(auth);
            let challenges: Vec<String> = r
                .headers()
                .get_all("www-authenticate")
                .iter()
                .map(|v| v.to_str().unwrap().to_string())
                .collect();
            assert!(challenges.first().is_some_and(|v| v.starts_with("Bearer")), "{method} {path} {auth:?}");
            // What makes a browser ask for the key, for the viewer.
            assert!(
                challenges.iter().any(|v| v.starts_with("Basic realm=")),
                "{method} {path} {challenges:?}"
            );
            let (s, problem) = checked(&path, &method, r);
            assert_eq!(s, StatusCode::UNAUTHORIZED, "{method} {path} with {auth:?}");
            let detail = problem.unwrap()["detail"].as_str().unwrap().to_string();
            let needle = if auth.is_none() { "HTTP Basic with the key as the password" } else { "not valid" };
            assert!(detail.contains(needle), "{detail}");
        }
    }
    assert_eq!(c.get(format!("{base}/no/such/route")).send().unwrap().status(), StatusCode::UNAUTHORIZED);
    // Either header, the scheme in any case; a stored hash matches its key.
    let ok = [
        c.get(format!("{base}/v1/scenes")).bearer_auth(KEY_A).send().unwrap(),
        c.get(format!("{base}/v1/scenes")).header("authorization", format!("bearer {KEY_B}")).send().unwrap(),
        c.get(format!("{base}/v1/scenes")).header("x-api-key", KEY_B).send().unwrap(),
        c.get(format!("{base}/metrics")).bearer_auth(KEY_A).send().unwrap(),
        // What a browser sends once its user typed the key into the Basic prompt.
        c.get(format!("{base}/")).basic_auth("viewer", Some(KEY_A)).send().unwrap(),
        c.get(format!("{base}/v1/scenes")).basic_auth(KEY_B, None::<&str>).send().unwrap(),
    ];
    for r in ok {
        assert_eq!(r.status(), StatusCode::OK);
    }
    let r = c.get(format!("{base}/v1/scenes")).basic_auth("viewer", Some("key-alpha")).send().unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "a wrong key in Basic");
}

#[test]
fn each_api_key_sees_only_its_own_scenes_and_renders_and_the_samples() {
    let (c, base) = (client(), keyed());
    let get = |key: &str, path: &str| c.get(format!("{base}{path}")).bearer_auth(key).send().unwrap();
    let r = upload_sample(&c, base, "fig9-alpha25", Some(KEY_A));
    assert_eq!(r.status(), StatusCode::CREATED);
    let scene = r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string();
    let body = json!({"scene": scene, "width": 8, "height": 8, "quality": "draft"});
    let r = c.post(format!("{base}/v1/renders")).bearer_auth(KEY_A).json(&body).send().unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let render = r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string();
    let t0 = Instant::now();
    while get(KEY_A, &format!("/v1/renders/{render}")).json::<Value>().unwrap()["status"] != "done" {
        assert!(t0.elapsed() < Duration::from_secs(30), "render {render} not done");
        std::thread::sleep(Duration::from_millis(20));
    }
    let ids = |v: Value, key: &str| -> Vec<String> {
        v[key].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap().to_string()).collect()
    };
    // Another key's scene is as absent as an unknown one: the same status and the same words.
    let theirs = get(KEY_B, &format!("/v1/scenes/{scene}"));
    assert_problem(theirs, StatusCode::NOT_FOUND, &format!("no scene with id {scene:?}"));
    let b_scenes = ids(get(KEY_B, "/v1/scenes").json().unwrap(), "scenes");
    assert!(b_scenes.contains(&"cornell".to_string()) && !b_scenes.contains(&scene), "{b_scenes:?}");
    assert!(ids(get(KEY_A, "/v1/scenes").json().unwrap(), "scenes").contains(&scene));
    let r = c.post(format!("{base}/v1/renders")).bearer_auth(KEY_B).json(&body).send().unwrap();
    assert_problem(r, StatusCode::UNPROCESSABLE_ENTITY, &format!("no scene with id {scene:?}"));
    // And so is another key's render, on every route.
    let unknown = format!("no render with id {render:?}");
    for path in ["", "/image.png", "/image.exr", "/mesh.png", "/events"] {
        assert_problem(get(KEY_B, &format!("/v1/renders/{render}{path}")), StatusCode::NOT_FOUND, &unknown);
    }
    let r = c.post(format!("{base}/v1/renders/{render}/cancel")).bearer_auth(KEY_B).send().unwrap();
    assert_problem(r, StatusCode::NOT_FOUND, &unknown);
    let r = c.delete(format!("{base}/v1/renders/{render}")).bearer_auth(KEY_B).send().unwrap();
    assert_problem(r, StatusCode::NOT_FOUND, &unknown);
    let r = c.delete(format!("{base}/v1/scenes/{scene}")).bearer_auth(KEY_B).send().unwrap();
    assert_problem(r, StatusCode::NOT_FOUND, &format!("no scene with id {scene:?}"));
    assert!(!ids(get(KEY_B, "/v1/renders").json().unwrap(), "renders").contains(&render));
    assert!(ids(get(KEY_A, "/v1/renders").json().unwrap(), "renders").contains(&render));
    assert_eq!(get(KEY_A, &format!("/v1/renders/{render}/image.png")).status(), StatusCode::OK);
    // The samples are everyone's: each key renders them, none deletes them.
    let sample = json!({"scene": "cornell", "width": 8, "height": 8, "quality": "draft"});
    let r = c.post(format!("{base}/v1/renders")).bearer_auth(KEY_B).json(&sample).send().unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let b_render = r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string();
    assert_eq!(get(KEY_A, &format!("/v1/renders/{b_render}")).status(), StatusCode::NOT_FOUND);
    let r = c.delete(format!("{base}/v1/scenes/cornell")).bearer_auth(KEY_B).send().unwrap();
    let (s, _) = checked("/v1/scenes/{id}", "DELETE", r);
    assert_eq!(s, StatusCode::FORBIDDEN);
    assert_eq!(get(KEY_A, "/v1/scenes/cornell").status(), StatusCode::OK);
    let r = c.delete(format!("{base}/v1/scenes/{scene}")).bearer_auth(KEY_A).send().unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
}

/// With importance on, a hierarchy is refined for its render's camera and image shape: a new
/// light on the same camera reuses it, a new camera or importance off solves afresh, and the
/// statistics say which importance refined the hierarchy.
#[test]
fn a_hierarchy_refined_for_a_camera_is_reused_for_that_camera_only() {
    // A server of its own: the shared one's view-reuse count is another test's assertion.
    let (c, base) = (client(), &start(Config { workers: 1, ..Config::default() }));
    let render = |extra: Value| {
        let mut body = json!({"scene": "cornell", "width": 32, "height": 32, "quality": "draft",
                              "solver": {"seed": 4243}, "importance": "view"});
        if let (Some(b), Value::Object(e)) = (body.as_object_mut(), extra) {
            b.extend(e);
        }
        let id = submit_ok(&c, base, &body);
        let v = wait(&c, base, &id, Duration::from_secs(30));
        assert_eq!(v["status"], "done", "{v}");
        v
    };
    let first = render(json!({}));
    assert_eq!(
        (first["stats"]["cache"].as_str(), first["stats"]["importance"].as_str()),
        (Some("miss"), Some("view"))
    );
    let relit = render(json!({"lights": {"light": [5.0, 5.0, 5.0]}}));
    assert_eq!(relit["stats"]["cache"], "hit", "{relit}");
    let scene = load_slice(samples::get("cornell").unwrap()).unwrap();
    let pos = scene.camera.position + scene.camera.right() * 0.3;
    let target = pos + scene.camera.forward;
    let moved = render(json!({"camera": {"position": pos.to_array(), "target": target.to_array()}}));
    assert_eq!(moved["stats"]["cache"], "miss", "{moved}");
    let off = render(json!({"importance": "off"}));
    assert_eq!(
        (off["stats"]["cache"].as_str(), off["stats"]["importance"].as_str()),
        (Some("miss"), Some("off"))
    );
    assert_problem(
        submit(&c, base, &json!({"scene": "cornell", "importance": "sometimes"})),
        StatusCode::BAD_REQUEST,
        "sometimes",
    );
}
