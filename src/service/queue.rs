//! The bounded FIFO of render jobs waiting for a worker: pushes past its capacity are refused
//! (`429`), and once closed for a shutdown it refuses every push and hands back what waited.

use std::collections::VecDeque;
use std::sync::Arc;

use parking_lot::{Condvar, Mutex};

use super::job::Job;

/// Why a job was not queued.
#[derive(Debug, PartialEq, Eq)]
pub enum Refused {
    /// The queue holds this many jobs already.
    Full(usize),
    /// The service is shutting down.
    Closed,
}

/// The bounded FIFO of queued jobs.
pub struct Queue {
    jobs: Mutex<QueueState>,
    ready: Condvar,
    capacity: usize,
}

struct QueueState {
    waiting: VecDeque<Arc<Job>>,
    closed: bool,
}

impl Queue {
    /// A queue of at most `capacity` waiting jobs.
    pub fn new(capacity: usize) -> Queue {
        let state = QueueState { waiting: VecDeque::new(), closed: false };
        Queue { jobs: Mutex::new(state), ready: Condvar::new(), capacity }
    }

    /// Enqueue, unless full or closed.
    pub fn push(&self, job: Arc<Job>) -> Result<(), Refused> {
        let mut q = self.jobs.lock();
        if q.closed {
            return Err(Refused::Closed);
        }
        if q.waiting.len() >= self.capacity {
            return Err(Refused::Full(q.waiting.len()));
        }
        q.waiting.push_back(job);
        self.ready.notify_one();
        Ok(())
    }

    /// Refuse every later push and hand back the jobs still waiting.
    pub fn close(&self) -> Vec<Arc<Job>> {
        let mut q = self.jobs.lock();
        q.closed = true;
        q.waiting.drain(..).collect()
    }

    /// Remove a waiting job; true when it was waiting.
    pub fn remove(&self, id: &str) -> bool {
        let mut q = self.jobs.lock();
        let before = q.waiting.len();
        q.waiting.retain(|j| j.id != id);
        q.waiting.len() != before
    }

    /// Jobs waiting.
    pub fn waiting(&self) -> usize {
        self.jobs.lock().waiting.len()
    }

    /// The next waiting job, waiting for one if none is.
    pub fn pop(&self) -> Arc<Job> {
        let mut q = self.jobs.lock();
        loop {
            if let Some(job) = q.waiting.pop_front() {
                return job;
            }
            self.ready.wait(&mut q);
        }
    }
}
