//! The browser viewer's routes over real HTTP: the page, every file it loads with its content
//! type and caching, and the default camera it orbits from (each answer checked against
//! `openapi.yaml`). The page in a real browser is `.ci/viewer`'s.

mod common;
#[allow(dead_code)]
mod openapi;

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use reqwest::blocking::{Client, Response};
use reqwest::header::HeaderMap;
use reqwest::StatusCode;
use serde_json::{json, Value};
use trirad::service::{run, AppState, Config};

/// One service for the file's tests, on an ephemeral port on its own runtime thread.
fn base() -> &'static str {
    static URL: OnceLock<String> = OnceLock::new();
    URL.get_or_init(|| {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let rt =
                tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
            rt.block_on(async move {
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
                let state = AppState::new(Config { workers: 1, ..Config::default() }).unwrap();
                tx.send(listener.local_addr().unwrap()).unwrap();
                run(listener, state, std::future::pending()).await.unwrap();
            });
        });
        format!("http://{}", rx.recv().unwrap())
    })
}

fn spec() -> &'static openapi::Spec {
    static SPEC: OnceLock<openapi::Spec> = OnceLock::new();
    SPEC.get_or_init(openapi::Spec::load)
}

fn client() -> Client {
    Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
}

/// An answer checked against the description of `GET template`: its status, headers and body.
struct Checked {
    status: StatusCode,
    headers: HeaderMap,
    text: String,
    json: Option<Value>,
}

impl Checked {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.get(name).map(|v| v.to_str().unwrap())
    }
}

fn checked(template: &str, r: Response) -> Checked {
    let status = r.status();
    let headers = r.headers().clone();
    let body = r.bytes().unwrap();
    let answer = openapi::Answer {
        status: status.as_u16(),
        content_type: headers.get("content-type").map(|v| v.to_str().unwrap()),
        headers: headers.keys().map(|k| k.as_str().to_string()).collect(),
        body: &body,
    };
    let json = spec().check(template, "GET", &answer).unwrap_or_else(|e| panic!("{e}"));
    Checked { status, headers, text: String::from_utf8_lossy(&body).into_owned(), json }
}

fn get(template: &str, path: &str) -> Checked {
    checked(template, client().get(format!("{}{path}", base())).send().unwrap())
}

/// The `/viewer/...` paths a text references: the page's `src`/`href`, a module's imports.
fn referenced(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for quote in ['"', '\''] {
        for part in text.split(quote) {
            if let Some(name) = part.strip_prefix("/viewer/").or_else(|| part.strip_prefix("./")) {
                if name.ends_with(".js") || name.ends_with(".css") {
                    out.push(format!("/viewer/{name}"));
                }
            }
        }
    }
    out
}

#[test]
fn the_page_is_html_and_every_file_it_loads_has_its_content_type() {
    let page = get("/", "/");
    assert_eq!(page.status, StatusCode::OK);
    assert_eq!(page.header("content-type"), Some("text/html; charset=utf-8"));
    assert_eq!(page.header("cache-control"), Some("no-cache"));
    assert!(page.header("content-security-policy").is_some_and(|p| p.contains("default-src 'self'")));
    assert!(page.text.contains("<title>trirad viewer</title>"));
    // The page's files, then the modules those import, each fetched once.
    let mut todo = referenced(&page.text);
    let mut seen = Vec::new();
    while let Some(path) = todo.pop() {
        if seen.contains(&path) {
            continue;
        }
        let file = get("/viewer/{file}", &path);
        assert_eq!(file.status, StatusCode::OK, "{path}");
        let want = if path.ends_with(".css") { "text/css" } else { "text/javascript" };
        assert_eq!(file.header("content-type"), Some(format!("{want}; charset=utf-8").as_str()), "{path}");
        assert_eq!(file.header("x-content-type-options"), Some("nosniff"), "{path}");
        todo.extend(referenced(&file.text));
        seen.push(path);
    }
    seen.sort();
    assert_eq!(seen, ["/viewer/api.js", "/viewer/app.js", "/viewer/orbit.js", "/viewer/style.css"]);
}

#[test]
fn an_unchanged_file_answers_304_to_its_etag() {
    let c = client();
    for (template, path) in [("/", "/"), ("/viewer/{file}", "/viewer/app.js")] {
        let first = get(template, path);
        let etag = first.header("etag").expect("an ETag").to_string();
        let again = c.get(format!("{}{path}", base())).header("if-none-match", &etag).send().unwrap();
        let again = checked(template, again);
        assert_eq!(again.status, StatusCode::NOT_MODIFIED, "{path}");
        assert!(again.text.is_empty());
        let other = c.get(format!("{}{path}", base())).header("if-none-match", "\"other\"").send().unwrap();
        assert_eq!(checked(template, other).status, StatusCode::OK, "{path}");
    }
}

#[test]
fn an_unknown_viewer_file_or_scene_is_a_problem_naming_it() {
    let file = get("/viewer/{file}", "/viewer/secret.txt");
    assert_eq!(file.status, StatusCode::NOT_FOUND);
    assert!(file.json.unwrap()["detail"].as_str().unwrap().contains("secret.txt"));
    let cam = get("/viewer/scenes/{id}/camera", "/viewer/scenes/nope/camera");
    assert_eq!(cam.status, StatusCode::NOT_FOUND);
    assert!(cam.json.unwrap()["detail"].as_str().unwrap().contains("nope"));
}

/// Submit a render and wait for its PNG.
fn png(c: &Client, body: &Value) -> image::RgbImage {
    let r = c.post(format!("{}/v1/renders", base())).json(body).send().unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let t0 = Instant::now();
    loop {
        let v: Value = c.get(format!("{}{location}", base())).send().unwrap().json().unwrap();
        match v["status"].as_str().unwrap() {
            "done" => break,
            "queued" | "running" => assert!(t0.elapsed() < Duration::from_secs(60), "{v}"),
            _ => panic!("{v}"),
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let bytes = c.get(format!("{}{location}/image.png", base())).send().unwrap().bytes().unwrap();
    image::load_from_memory(&bytes).unwrap().to_rgb8()
}

/// The renders of `a` and `b` within a quarter of an 8-bit step of each other on the mean. A
/// look-at rebuilds the camera's frame in f32 (a normalisation and two cross products), so a ray
/// may move by an ulp and flip a pixel on an edge, far below one step on the mean.
fn assert_renders_alike(c: &Client, a: &Value, b: &Value) {
    let (own, looked) = (png(c, a), png(c, b));
    let diff: u64 = own.as_raw().iter().zip(looked.as_raw()).map(|(a, b)| u64::from(a.abs_diff(*b))).sum();
    let mean = diff as f64 / own.as_raw().len() as f64;
    assert!(mean < 0.25, "mean difference {mean} of 255");
}

#[test]
fn the_default_camera_as_a_look_at_renders_the_scene_s_own_view() {
    let cam = get("/viewer/scenes/{id}/camera", "/viewer/scenes/cornell/camera").json.unwrap();
    let body = json!({"scene": "cornell", "width": 32, "height": 32, "quality": "draft"});
    let mut with_camera = body.clone();
    with_camera["camera"] = cam;
    let c = client();
    assert_renders_alike(&c, &body, &with_camera);
}

/// A scene the importer moved to the origin (the Cornell box under a node 10^6 m off) still
/// gives and takes cameras in the file's coordinates: its look-at is where the file puts the
/// eye, and renders the scene's own view.
#[test]
fn a_far_scene_s_look_at_is_in_the_file_s_coordinates_and_renders_its_own_view() {
    let c = client();
    let r = c
        .post(format!("{}/v1/scenes", base()))
        .header("content-type", "model/gltf+json")
        .body(common::cornell_gltf_moved([1e6, 0.0, -1e6]))
        .send()
        .unwrap();
    assert!(r.status().is_success(), "{}", r.text().unwrap());
    let id = r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string();
    let near = get("/viewer/scenes/{id}/camera", "/viewer/scenes/cornell/camera").json.unwrap();
    let far = get("/viewer/scenes/{id}/camera", &format!("/viewer/scenes/{id}/camera")).json.unwrap();
    for (axis, off) in [(0, 1e6), (1, 0.0), (2, -1e6)] {
        let (a, b) = (near["position"][axis].as_f64().unwrap(), far["position"][axis].as_f64().unwrap());
        assert!((b - a - off).abs() < 1e-3, "axis {axis}: {a} at home, {b} moved");
    }
    let body = json!({"scene": id, "width": 32, "height": 32, "quality": "draft"});
    let mut with_camera = body.clone();
    with_camera["camera"] = far;
    assert_renders_alike(&c, &body, &with_camera);
}
