//! The HTTP service over real HTTP on a real port: renders, the hierarchy cache, cancellation,
//! the queue bound, problem+json errors and the OpenAPI description.

use std::collections::BTreeMap;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use reqwest::blocking::Client;
use reqwest::StatusCode;
use serde_json::{json, Value};
use trirad::pipeline::{render_scene, RenderSettings};
use trirad::render::{relative_rmse, Image};
use trirad::scene::{load_slice, samples};
use trirad::service::{run, AppState, Config, Limits};
use trirad::solver::{Quality, Silent};
use trirad::Rgb;

/// Start a service on an ephemeral port on its own runtime thread; returns the base URL.
fn start(config: Config) -> String {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let state = AppState::new(config).unwrap();
            tx.send(listener.local_addr().unwrap()).unwrap();
            run(listener, state, std::future::pending()).await.unwrap();
        });
    });
    format!("http://{}", rx.recv().unwrap())
}

/// The service most tests share (default limits).
fn shared() -> &'static str {
    static URL: OnceLock<String> = OnceLock::new();
    URL.get_or_init(|| start(Config { workers: 1, ..Config::default() }))
}

fn client() -> Client {
    Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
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
    // The kept view is re-weighed, not shaded again: a fifth of the fresh render's time is a
    // loose bound (measured 80x faster on the normal-quality Cornell box; see the README).
    let first_total =
        wait(&c, base, &first, Duration::from_secs(1))["stats"]["timings_s"]["total"].as_f64().unwrap();
    let lit_total = v["stats"]["timings_s"]["total"].as_f64().unwrap();
    assert!(
        lit_total < first_total / 5.0,
        "relight {lit_total} s against the fresh render's {first_total} s"
    );
    let relit = exr(&c, base, &lit);
    assert!(relative_rmse(&relit, &original) > 0.05, "a new light colour must change the image");

    let scene = load_slice(samples::get("cornell").unwrap()).unwrap();
    let mut params = Quality::Draft.params();
    params.seed = 7;
    let lights = BTreeMap::from([("light".to_string(), Rgb::new(20.0, 40.0, 60.0))]);
    let settings = RenderSettings { width: 64, height: 64, params, lights, camera: None, mesh: false };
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
fn a_cancelled_job_stops_within_seconds() {
    let (c, base) = (client(), shared());
    let id =
        submit_ok(&c, base, &json!({"scene": "cube-slabs", "width": 512, "height": 512, "quality": "high"}));
    std::thread::sleep(Duration::from_millis(300));
    let r = c.get(format!("{base}/v1/renders/{id}/image.png")).send().unwrap();
    assert_problem(r, StatusCode::CONFLICT, "no image yet");
    let t0 = Instant::now();
    let r = c.delete(format!("{base}/v1/renders/{id}")).send().unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let v = wait(&c, base, &id, Duration::from_secs(5));
    assert_eq!(v["status"], "cancelled", "{v}");
    assert!(t0.elapsed() < Duration::from_secs(3), "cancel took {:?}", t0.elapsed());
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
    assert_problem(
        submit(
            &c,
            base,
            &json!({"scene": "cornell", "camera": {"position": [0, 0, 0], "target": [0, 0, 0]}}),
        ),
        StatusCode::BAD_REQUEST,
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
            assert_problem(r, StatusCode::TOO_MANY_REQUESTS, "queue");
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
        c.delete(format!("{base}/v1/renders/{id}")).send().unwrap();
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
    assert_problem(r, StatusCode::PAYLOAD_TOO_LARGE, "4096 bytes");
    healthy(&c, base);
}

#[test]
fn sixteen_concurrent_clients_all_get_their_image() {
    let base = shared();
    let handles: Vec<_> = (0..16)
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
    let r = c
        .post(format!("{base}/v1/scenes"))
        .header("content-type", "model/gltf+json")
        .body(samples::get("fig9-alpha25").unwrap())
        .send()
        .unwrap();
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

/// Every (path, method) of openapi.yaml with its documented statuses, by a line scan.
fn documented() -> Vec<(String, String, Vec<u16>)> {
    let mut out: Vec<(String, String, Vec<u16>)> = Vec::new();
    let mut path = None;
    let mut in_paths = false;
    for line in trirad::service::OPENAPI_YAML.lines() {
        let indent = line.len() - line.trim_start().len();
        let t = line.trim();
        if indent == 0 {
            in_paths = t == "paths:";
            continue;
        }
        if !in_paths || t.is_empty() || t.starts_with('#') {
            continue;
        }
        if indent == 2 && t.starts_with('/') {
            path = Some(t.trim_end_matches(':').to_string());
        } else if indent == 4 && ["get:", "post:", "delete:", "put:"].contains(&t) {
            out.push((path.clone().unwrap(), t.trim_end_matches(':').to_uppercase(), Vec::new()));
        } else if indent == 8 {
            let key = t.split(':').next().unwrap_or("").trim_matches('"').trim_matches('\'');
            if let Ok(code) = key.parse::<u16>() {
                if let Some(last) = out.last_mut() {
                    last.2.push(code);
                }
            }
        }
    }
    out
}

#[test]
fn every_documented_route_answers_a_documented_status() {
    let (c, base) = (client(), shared());
    let served = c.get(format!("{base}/openapi.yaml")).send().unwrap().text().unwrap();
    assert_eq!(served, trirad::service::OPENAPI_YAML);
    let routes = documented();
    assert!(routes.len() >= 13, "{routes:?}");
    let render =
        submit_ok(&c, base, &json!({"scene": "cornell", "width": 16, "height": 16, "quality": "draft"}));
    wait(&c, base, &render, Duration::from_secs(30));
    for (path, method, codes) in routes {
        let url = format!(
            "{base}{}",
            path.replace("{id}", if path.starts_with("/v1/scenes") { "nope" } else { &render })
        );
        let r = match method.as_str() {
            "GET" => c.get(&url).send().unwrap(),
            "POST" => c.post(&url).header("content-type", "application/json").body("{}").send().unwrap(),
            // Deleting the shared render or a sample scene would disturb other tests.
            "DELETE" => c.delete(url.replace(&render, "nope")).send().unwrap(),
            _ => continue,
        };
        let s = r.status().as_u16();
        assert!(codes.contains(&s), "{method} {path}: status {s} not among {codes:?}");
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
