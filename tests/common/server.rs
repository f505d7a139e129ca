//! The real `trirad serve` as a child process on an ephemeral port, for tests that need the
//! binary itself (signals, its own memory), and the HTTP calls they share.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use reqwest::blocking::Client;
use serde_json::Value;

/// A `trirad serve` child on an ephemeral port, with its log lines.
pub struct Server {
    pub child: Child,
    pub base: String,
    /// The lines logged before the address.
    pub startup_log: Vec<String>,
    log: Receiver<String>,
}

impl Server {
    /// `trirad serve --addr 127.0.0.1:0 ARGS...`, once it logs its address.
    pub fn start(args: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_trirad"))
            .args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, log) = channel();
        for out in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    let _ = tx.send(line);
                }
            });
        }
        let t0 = Instant::now();
        let mut startup_log = Vec::new();
        let base = loop {
            let line = log.recv_timeout(Duration::from_secs(30)).expect("the server logs its address");
            startup_log.push(line.clone());
            if let Some(at) = line.find("listening on http://") {
                let url: String = line[at + "listening on ".len()..]
                    .chars()
                    .take_while(|c| !c.is_whitespace() && !matches!(c, '\u{1b}' | '"'))
                    .collect();
                break url;
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "no address logged");
        };
        Server { child, base, startup_log, log }
    }

    /// Stop the process at once (SIGKILL: no drain, no flush) and reap it.
    pub fn kill9(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// Send SIGTERM.
    pub fn sigterm(&self) {
        let ok = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status().unwrap();
        assert!(ok.success());
    }

    /// Wait for the process to exit, at most `limit`.
    pub fn wait_exit(&mut self, limit: Duration) -> (ExitStatus, Duration) {
        let t0 = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return (status, t0.elapsed());
            }
            if t0.elapsed() > limit {
                let _ = self.child.kill();
                panic!("trirad serve still running {limit:?} after SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The log lines so far.
    pub fn log_lines(&self) -> Vec<String> {
        self.log.try_iter().collect()
    }

    /// The child's peak resident memory (VmHWM) in MB, on Linux.
    pub fn peak_rss_mb(&self) -> Option<f64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb / 1000.0)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn client() -> Client {
    Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
}

pub fn submit(c: &Client, base: &str, body: &Value) -> String {
    let r = c.post(format!("{base}/v1/renders")).json(body).send().unwrap();
    assert_eq!(r.status(), reqwest::StatusCode::ACCEPTED);
    r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string()
}

pub fn status(c: &Client, base: &str, id: &str) -> Value {
    c.get(format!("{base}/v1/renders/{id}")).send().unwrap().json().unwrap()
}

pub fn wait_running(c: &Client, base: &str, id: &str) {
    let t0 = Instant::now();
    while status(c, base, id)["status"] != "running" {
        assert!(t0.elapsed() < Duration::from_secs(20), "job {id} never ran");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Follow a job's event stream to its end in a thread; yields the last status event's data.
pub fn follow(base: &str, id: &str) -> JoinHandle<Value> {
    let url = format!("{base}/v1/renders/{id}/events");
    let (ready_tx, ready_rx) = channel();
    let handle = std::thread::spawn(move || {
        let r = client().get(url).send().unwrap();
        ready_tx.send(()).unwrap();
        let text = r.text().unwrap();
        let last = text.lines().rev().find_map(|l| l.strip_prefix("data:")).unwrap().trim().to_string();
        serde_json::from_str(&last).unwrap()
    });
    ready_rx.recv_timeout(Duration::from_secs(10)).unwrap();
    handle
}
