//! The command line: a local render is bounded by what it is given, not by the service's
//! defaults, and says which limit stopped it; every command that loads a scene says its
//! warnings on stderr unless `--quiet`; `--progress` off a terminal is lines a log can keep.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

/// `trirad render SCENE` at 16x16 with `limits`, to `out`.
fn render(scene: &str, limits: &[&str], out: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_trirad"))
        .args(["render", scene, "--width", "16", "--height", "16"])
        .args(limits)
        .arg("--out")
        .arg(out)
        .output()
        .expect("trirad runs")
}

/// A fresh directory of this test's own, removed when dropped.
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("trirad-cli-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("a scratch directory");
        Scratch(dir)
    }
    fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Render `scene` with `limits` and check it fails with an error that `names` the limit, leaving
/// no image behind.
fn refused(scene: &str, limits: &[&str], out: &std::path::Path, names: &str) {
    let run = render(scene, limits, out);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{scene} rendered within {limits:?}: {stderr}");
    assert!(stderr.contains(names), "the error does not name the limit ({names}): {stderr}");
    assert!(!out.exists(), "an image was written by a failed render");
}

#[test]
fn a_render_past_its_triple_limit_fails_naming_it_and_writes_nothing() {
    let dir = Scratch::new("triples");
    let out = dir.path().join("cornell.png");
    refused("cornell", &["--max-triples", "50"], &out, "limit of 50 triples");
    // The same render within a limit it fits in.
    let run = render("cornell", &["--max-triples", "10000000"], &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(out.exists());
}

#[test]
fn a_render_past_its_link_memory_fails_naming_it_and_writes_nothing() {
    let dir = Scratch::new("memory");
    refused("cube-slabs", &["--max-memory-mb", "1"], &dir.path().join("cube.png"), "MB of link memory");
}

/// `trirad ARGS`.
fn trirad<I: AsRef<OsStr>>(args: impl IntoIterator<Item = I>) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_trirad")).args(args).output().expect("trirad runs")
}

/// A tiny draft `trirad render SCENE` into `dir` with `extra` arguments; it must succeed.
fn render_ok(scene: &Path, extra: &[&str], dir: &Path) -> String {
    tiny_ok("render", scene, &["--quality", "draft"], extra, dir)
}

/// A tiny `trirad reference SCENE` into `dir` with `extra` arguments; it must succeed.
fn reference_ok(scene: &Path, extra: &[&str], dir: &Path) -> String {
    tiny_ok("reference", scene, &["--spp", "4"], extra, dir)
}

/// `trirad COMMAND SCENE` at 16x16 with its `effort` arguments, an EXR into `dir`, then
/// `extra`; it must succeed. Its stderr.
fn tiny_ok(command: &str, scene: &Path, effort: &[&str], extra: &[&str], dir: &Path) -> String {
    let out = dir.join(format!("{command}.exr"));
    let mut args: Vec<&OsStr> = vec![command.as_ref(), scene.as_ref()];
    args.extend(["--width", "16", "--height", "16"].map(OsStr::new));
    args.extend(effort.iter().map(OsStr::new));
    args.push("--out".as_ref());
    args.push(out.as_ref());
    args.extend(extra.iter().map(OsStr::new));
    succeeded(trirad(args))
}

/// The stderr of a run that exited 0.
fn succeeded(run: std::process::Output) -> String {
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "exit {:?}: {stderr}", run.status);
    stderr
}

fn warning_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.starts_with("warning: ")).collect()
}

/// `scenes/cornell.gltf` with its lamp dark (so nothing emits) and its white walls metallic at
/// roughness 1 (a lobe as broad as Lambertian, which the import approximates and says so).
fn unlit_cornell(dir: &Path) -> PathBuf {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/cornell.gltf");
    let text = std::fs::read_to_string(path).expect("scenes/cornell.gltf is in the checkout");
    let mut doc: serde_json::Value = serde_json::from_str(&text).expect("scenes/cornell.gltf is JSON");
    let Some(materials) = doc["materials"].as_array_mut() else { panic!("cornell has no materials") };
    for m in materials.iter_mut() {
        m["emissiveFactor"] = serde_json::json!([0.0, 0.0, 0.0]);
        if m["name"] == "white" {
            m["pbrMetallicRoughness"]["metallicFactor"] = serde_json::json!(1.0);
        }
    }
    let out = dir.join("unlit-cornell.gltf");
    std::fs::write(&out, doc.to_string()).expect("the unlit scene is written");
    out
}

#[test]
fn a_render_of_a_scene_without_an_emitter_prints_its_warnings_and_lists_them_in_the_stats() {
    let dir = Scratch::new("no-emitter");
    let scene = unlit_cornell(dir.path());
    let stats = dir.path().join("stats.json");
    let stats_arg = stats.to_str().expect("a UTF-8 temporary path");
    let stderr = render_ok(&scene, &["--stats", stats_arg], dir.path());
    let warnings = warning_lines(&stderr);
    assert!(warnings.iter().any(|l| l.starts_with("warning: no emitter")), "{stderr}");
    assert!(warnings.iter().any(|l| l.contains("modelled as Lambertian")), "{stderr}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats written")).expect("stats JSON");
    let listed: Vec<String> = stats["warnings"]
        .as_array()
        .expect("stats.warnings is a list")
        .iter()
        .map(|w| format!("warning: {}", w.as_str().expect("a warning is a string")))
        .collect();
    assert_eq!(warnings, listed, "stderr says what the statistics list");
}

#[test]
fn a_light_override_that_names_nothing_is_warned_about_by_name() {
    let dir = Scratch::new("unmatched");
    let stderr = render_ok(Path::new("cornell"), &["--light", "nosuchname=1,1,1"], dir.path());
    let warnings = warning_lines(&stderr);
    assert!(warnings.iter().any(|l| l.contains("\"nosuchname\"")), "{stderr}");
    assert!(!warnings.iter().any(|l| l.contains("no emitter")), "cornell has its lamp: {stderr}");
}

#[test]
fn quiet_silences_the_warnings_but_not_the_errors() {
    let dir = Scratch::new("quiet");
    let scene = unlit_cornell(dir.path());
    let args = ["--light", "nosuchname=1,1,1", "--quiet"];
    for stderr in [render_ok(&scene, &args, dir.path()), reference_ok(&scene, &args, dir.path())] {
        assert!(warning_lines(&stderr).is_empty(), "warnings under --quiet: {stderr}");
    }
    let out = dir.path().join("x.png");
    let missing = dir.path().join("no-such-scene.gltf");
    let run =
        trirad([OsStr::new("render"), missing.as_ref(), "--quiet".as_ref(), "--out".as_ref(), out.as_ref()]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).starts_with("trirad: "), "the error is printed");
}

#[test]
fn a_reference_prints_the_warnings_a_render_prints() {
    let dir = Scratch::new("reference");
    let scene = unlit_cornell(dir.path());
    let args = ["--light", "nosuchname=1,1,1"];
    let rendered = render_ok(&scene, &args, dir.path());
    let referenced = reference_ok(&scene, &args, dir.path());
    let warnings = warning_lines(&referenced);
    assert!(warnings.iter().any(|l| l.starts_with("warning: no emitter")), "{referenced}");
    assert!(warnings.iter().any(|l| l.contains("modelled as Lambertian")), "{referenced}");
    assert!(warnings.iter().any(|l| l.contains("\"nosuchname\"")), "{referenced}");
    assert_eq!(warnings, warning_lines(&rendered), "the same warnings, each once");
    // A sky lights the scene: neither says it is black.
    for stderr in [
        render_ok(&scene, &["--sky", "1,1,1"], dir.path()),
        reference_ok(&scene, &["--sky", "1,1,1"], dir.path()),
    ] {
        assert!(!stderr.contains("no emitter"), "{stderr}");
        assert!(stderr.contains("modelled as Lambertian"), "{stderr}");
    }
}

/// `progress: LABEL N%` as (LABEL, N).
fn progress_line(line: &str) -> Option<(&str, u32)> {
    let rest = line.strip_prefix("progress: ")?;
    let (label, percent) = rest.rsplit_once(' ')?;
    Some((label, percent.strip_suffix('%')?.parse().ok()?))
}

#[test]
fn progress_off_a_terminal_is_lines_that_never_go_back_within_a_phase_and_end_with_a_newline() {
    let dir = Scratch::new("progress");
    let stderr = render_ok(Path::new("cornell"), &["--progress", "--threads", "2"], dir.path());
    assert!(stderr.ends_with('\n'), "no final newline: {stderr:?}");
    assert!(!stderr.contains('\r'), "carriage returns off a terminal: {stderr:?}");
    let lines: Vec<(&str, u32)> = stderr
        .lines()
        .map(|l| progress_line(l).unwrap_or_else(|| panic!("not a progress line: {l:?} in {stderr}")))
        .collect();
    assert!(lines.iter().any(|(label, _)| *label == "refine"), "{stderr}");
    assert_eq!(lines.last().copied(), Some(("image", 100)), "{stderr}");
    let mut done: Vec<&str> = Vec::new();
    for (i, &(label, percent)) in lines.iter().enumerate() {
        let Some(&(previous, before)) = i.checked_sub(1).map(|j| &lines[j]) else { continue };
        if label == previous {
            assert!(percent >= before, "{label} went back from {before}% to {percent}%: {stderr}");
        } else {
            assert!(!done.contains(&label), "{label} again after {previous}: {stderr}");
            done.push(previous);
        }
    }
    for label in lines.iter().map(|l| l.0) {
        let n = lines.iter().filter(|l| l.0 == label).count();
        assert!(n <= 12, "{n} lines for {label}: one at its start, one per tenth, one at the end: {stderr}");
    }
}

/// `--camera` replaces the scene's camera in `render` and in `reference` alike (the two images
/// of a close-up agree, and differ from the scene camera's), and a camera that names no view is
/// refused, naming the flag.
#[test]
fn a_camera_from_the_command_line_is_the_one_both_renderers_use() {
    let dir = Scratch::new("camera");
    let camera = "--camera=-0.5,1.1,0.7:-1.7,0.45,-0.6:26";
    let run = |args: &[&str], out: &str| {
        let path = dir.path().join(out);
        let o = Command::new(env!("CARGO_BIN_EXE_trirad"))
            .args(args)
            .arg("--out")
            .arg(&path)
            .output()
            .expect("runs");
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        path
    };
    let size = ["--width", "32", "--height", "32"];
    let ours =
        run(&[&["render", "cube-slabs", "--quality", "normal", camera][..], &size].concat(), "ours.exr");
    let theirs = run(&[&["reference", "cube-slabs", "--spp", "1024", camera][..], &size].concat(), "ref.exr");
    let default = run(&[&["render", "cube-slabs", "--quality", "draft"][..], &size].concat(), "default.exr");
    let compare = |a: &Path, b: &Path| -> f64 {
        let o =
            Command::new(env!("CARGO_BIN_EXE_trirad")).arg("compare").args([a, b]).output().expect("runs");
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("compare prints JSON");
        v["rel_rmse"].as_f64().expect("rel_rmse")
    };
    let (same, other) = (compare(&ours, &theirs), compare(&default, &theirs));
    eprintln!("close-up against its reference {same}, the scene camera's against it {other}");
    assert!(
        same < 0.2 && other > 2.5 * same,
        "close-up against its reference {same}, the scene camera's {other}"
    );
    for bad in ["1,1,1:1,1,1", "1,1:2,2,2", "0,0,0:0,0,-1:0", "0,0,0:0,1e300,0"] {
        let o = Command::new(env!("CARGO_BIN_EXE_trirad"))
            .args(["render", "cube-slabs", &format!("--camera={bad}"), "--out"])
            .arg(dir.path().join("bad.png"))
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && stderr.contains("--camera"), "{bad}: {stderr}");
    }
}
