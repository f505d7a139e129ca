//! The command line's own limits: a local render is bounded by what it is given, not by the
//! service's defaults, and says which limit stopped it.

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
