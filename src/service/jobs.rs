//! Every render job by id, with the expiry of finished ones.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use parking_lot::Mutex;

use super::job::{Job, JobOutput, Status};

/// Every job by id, with the expiry of finished ones.
pub struct Jobs {
    map: Mutex<HashMap<String, Arc<Job>>>,
    next: AtomicU64,
    ttl: Duration,
    max_finished: usize,
    max_bytes: u64,
}

impl Jobs {
    /// A registry that forgets finished jobs after `ttl` and keeps at most `max_finished`
    /// holding at most `max_bytes` of images.
    pub fn new(ttl: Duration, max_finished: usize, max_bytes: u64) -> Jobs {
        Jobs { map: Mutex::new(HashMap::new()), next: AtomicU64::new(0), ttl, max_finished, max_bytes }
    }

    /// Start fresh ids past `n` (the highest number of a kept record).
    pub fn continue_after(&self, n: u64) {
        self.next.fetch_max(n, Ordering::Relaxed);
    }

    /// A new, unique render id.
    pub fn fresh_id(&self) -> String {
        let n = self.next.fetch_add(1, Ordering::Relaxed) + 1;
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        format!("r{n}-{:08x}", nanos ^ (n as u32).wrapping_mul(0x9e37_79b9))
    }

    /// Register a job.
    pub fn insert(&self, job: Arc<Job>) {
        self.map.lock().insert(job.id.clone(), job);
    }

    /// Forget a job (a refused submission, a deleted render); returns it.
    pub fn remove(&self, id: &str) -> Option<Arc<Job>> {
        self.map.lock().remove(id)
    }

    /// Look a job up.
    pub fn get(&self, id: &str) -> Option<Arc<Job>> {
        self.map.lock().get(id).cloned()
    }

    /// Every job, newest id order not guaranteed.
    pub fn all(&self) -> Vec<Arc<Job>> {
        self.map.lock().values().cloned().collect()
    }

    /// Jobs not yet in a terminal state (once the queue is closed: the jobs on a worker).
    pub fn unfinished(&self) -> Vec<Arc<Job>> {
        self.map.lock().values().filter(|j| !j.state.borrow().status.is_terminal()).cloned().collect()
    }

    /// Ids of the queued and running jobs of scene `scene`, sorted.
    pub fn using_scene(&self, scene: &str) -> Vec<String> {
        let mut ids: Vec<String> = self
            .map
            .lock()
            .values()
            .filter(|j| {
                let v = j.state.borrow();
                v.scene == scene && !v.status.is_terminal()
            })
            .map(|j| j.id.clone())
            .collect();
        ids.sort();
        ids
    }

    /// Jobs per state.
    pub fn counts(&self) -> Vec<(&'static str, usize)> {
        let views: Vec<Status> = self.map.lock().values().map(|j| j.state.borrow().status).collect();
        Status::ALL.iter().map(|s| (s.name(), views.iter().filter(|v| *v == s).count())).collect()
    }

    /// Drop finished jobs past their time, then the oldest beyond the count and byte bounds;
    /// returns the ids dropped.
    pub fn prune(&self) -> Vec<String> {
        let now = Instant::now();
        let mut map = self.map.lock();
        let mut dropped = Vec::new();
        map.retain(|id, j| {
            let keep = j.finished_at().is_none_or(|t| now.duration_since(t) < self.ttl);
            if !keep {
                dropped.push(id.clone());
            }
            keep
        });
        let mut finished: Vec<(Instant, String, u64)> = map
            .values()
            .filter_map(|j| {
                let bytes = j.output.get().map_or(0, JobOutput::bytes);
                j.finished_at().map(|t| (t, j.id.clone(), bytes))
            })
            .collect();
        finished.sort();
        let mut count = finished.len();
        let mut bytes: u64 = finished.iter().map(|f| f.2).sum();
        for (_, id, b) in &finished {
            if count <= self.max_finished && bytes <= self.max_bytes {
                break;
            }
            map.remove(id);
            dropped.push(id.clone());
            count -= 1;
            bytes -= b;
        }
        dropped
    }

    /// Bytes of images the finished jobs hold.
    pub fn finished_bytes(&self) -> u64 {
        self.map.lock().values().filter_map(|j| j.output.get()).map(JobOutput::bytes).sum()
    }
}
