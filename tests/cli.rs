//! The command line's own limits: a local render is bounded by what it is given, not by the
//! service's defaults, and says which limit stopped it.

use std::process::Command;

fn trirad() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trirad"))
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

#[test]
fn a_render_past_its_triple_limit_fails_naming_it_and_writes_nothing() {
    let dir = Scratch::new("triples");
    let out = dir.path().join("cornell.png");
    let run = trirad()
        .args(["render", "cornell", "--width", "16", "--height", "16", "--max-triples", "50", "--out"])
        .arg(&out)
        .output()
        .expect("trirad runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "the render succeeded past 50 triples: {stderr}");
    assert!(stderr.contains("limit of 50 triples"), "the error does not name the limit: {stderr}");
    assert!(!out.exists(), "an image was written by a failed render");

    // The same render within a limit it fits in.
    let run = trirad()
        .args(["render", "cornell", "--width", "16", "--height", "16", "--max-triples", "10000000", "--out"])
        .arg(&out)
        .output()
        .expect("trirad runs");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(out.exists());
}

#[test]
fn a_render_past_its_link_memory_fails_naming_it() {
    let dir = Scratch::new("memory");
    let out = dir.path().join("cube.png");
    let run = trirad()
        .args(["render", "cube-slabs", "--width", "16", "--height", "16", "--max-memory-mb", "1", "--out"])
        .arg(&out)
        .output()
        .expect("trirad runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "the render succeeded in 1 MB of links: {stderr}");
    assert!(stderr.contains("MB of link memory"), "the error does not name the limit: {stderr}");
}
