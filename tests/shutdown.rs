//! Graceful shutdown of the real `trirad serve` process on SIGTERM: queued renders are
//! cancelled at once, running ones get `--shutdown-grace-s` to finish and are cancelled after
//! it, new renders are refused with `503` meanwhile, and the process exits with success.

#![cfg(unix)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use reqwest::blocking::Client;
use serde_json::{json, Value};

/// A `trirad serve` child on an ephemeral port, with its log lines.
struct Server {
    child: Child,
    base: String,
    log: Receiver<String>,
}

impl Server {
    fn start(grace_s: &str) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_trirad"))
            .args(["serve", "--addr", "127.0.0.1:0", "--workers", "1", "--shutdown-grace-s", grace_s])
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
        let base = loop {
            let line = log.recv_timeout(Duration::from_secs(30)).expect("the server logs its address");
            if let Some(at) = line.find("listening on http://") {
                let url: String = line[at + "listening on ".len()..]
                    .chars()
                    .take_while(|c| !c.is_whitespace() && *c != '\u{1b}')
                    .collect();
                break url;
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "no address logged");
        };
        Server { child, base, log }
    }

    fn sigterm(&self) {
        let ok = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status().unwrap();
        assert!(ok.success());
    }

    /// Wait for the process to exit, at most `limit`.
    fn wait_exit(&mut self, limit: Duration) -> (ExitStatus, Duration) {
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

    fn log_lines(&self) -> Vec<String> {
        self.log.try_iter().collect()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn client() -> Client {
    Client::builder().timeout(Duration::from_secs(60)).build().unwrap()
}

fn submit(c: &Client, base: &str, body: &Value) -> String {
    let r = c.post(format!("{base}/v1/renders")).json(body).send().unwrap();
    assert_eq!(r.status(), reqwest::StatusCode::ACCEPTED);
    r.json::<Value>().unwrap()["id"].as_str().unwrap().to_string()
}

fn status(c: &Client, base: &str, id: &str) -> Value {
    c.get(format!("{base}/v1/renders/{id}")).send().unwrap().json().unwrap()
}

fn wait_running(c: &Client, base: &str, id: &str) {
    let t0 = Instant::now();
    while status(c, base, id)["status"] != "running" {
        assert!(t0.elapsed() < Duration::from_secs(20), "job {id} never ran");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Follow a job's event stream to its end in a thread; yields the last status event's data.
fn follow(base: &str, id: &str) -> JoinHandle<Value> {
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

#[test]
fn sigterm_cancels_jobs_past_the_grace_and_exits_with_success() {
    let mut server = Server::start("0.5");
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
    let mut server = Server::start("60");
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
