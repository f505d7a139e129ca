//! The service's configuration: the listen address, the worker pool, the cache and the limits
//! on what one client may ask for. `trirad serve` fills it from flags and `TRIRAD_*` variables
//! (docs/SERVICE.md, "Limits and memory"); tests build it directly.

use std::path::PathBuf;
use std::time::Duration;

use super::auth::ApiKeys;

/// Bounds on what one client can ask for, and on what the service keeps.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Largest request body (a scene upload), in bytes.
    pub body_bytes: usize,
    /// Largest JSON request body (a render request), in bytes.
    pub json_body_bytes: usize,
    /// Most input patches (polygons after import) of an uploaded scene.
    pub scene_patches: usize,
    /// Most elements (leaf patches) one job's refinement may create.
    pub max_elements: usize,
    /// Most linked triples one job's refinement may create.
    pub max_triples: usize,
    /// Most megabytes one job may hold (its links, hierarchy and image terms).
    pub max_job_memory_mb: usize,
    /// Most megabytes of heap the whole service may hold; each job gets at most its share
    /// beside the cache ([`Config::job_memory_mb`]).
    pub max_memory_mb: usize,
    /// Most jobs waiting for a worker; more get `429`.
    pub max_queue: usize,
    /// Largest image width and height (at most 4096, the bound `openapi.yaml` states).
    pub max_dimension: u32,
    /// Most time one job may run before it fails.
    pub job_timeout: Duration,
    /// How long a finished job (and its images) is kept.
    pub finished_ttl: Duration,
    /// Most finished jobs kept; the oldest go first.
    pub max_finished: usize,
    /// Most bytes of encoded images the finished jobs may hold; the oldest go first.
    pub finished_bytes: u64,
}

/// The largest image side `openapi.yaml` allows.
pub const MAX_IMAGE_SIDE: u32 = 4096;

impl Default for Limits {
    fn default() -> Self {
        Limits {
            body_bytes: 64 << 20,
            json_body_bytes: 1 << 20,
            scene_patches: 200_000,
            max_elements: 2_000_000,
            max_triples: 20_000_000,
            max_job_memory_mb: 4096,
            max_memory_mb: default_memory_mb(),
            max_queue: 64,
            max_dimension: MAX_IMAGE_SIDE,
            job_timeout: Duration::from_secs(600),
            finished_ttl: Duration::from_secs(3600),
            max_finished: 256,
            finished_bytes: 1 << 30,
        }
    }
}

impl Limits {
    /// Check every limit is usable; the message names the first that is not.
    pub fn validate(&self) -> Result<(), String> {
        let at_least_one = [
            ("the request body limit", self.body_bytes as u64),
            ("the JSON body limit", self.json_body_bytes as u64),
            ("the scene patch limit", self.scene_patches as u64),
            ("the element limit", self.max_elements as u64),
            ("the triple limit", self.max_triples as u64),
            ("the memory limit per job", self.max_job_memory_mb as u64),
            ("the service's memory budget", self.max_memory_mb as u64),
            ("the queue length limit", self.max_queue as u64),
            ("the finished-job count bound", self.max_finished as u64),
            ("the finished-job byte bound", self.finished_bytes),
        ];
        for (what, v) in at_least_one {
            if v == 0 {
                return Err(format!("{what} must be at least 1"));
            }
        }
        if !(1..=MAX_IMAGE_SIDE).contains(&self.max_dimension) {
            return Err(format!(
                "the image side limit must be in 1..={MAX_IMAGE_SIDE}, got {}",
                self.max_dimension
            ));
        }
        if self.job_timeout.is_zero() {
            return Err("the time limit per job must be positive".into());
        }
        Ok(())
    }
}

/// Service configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// Address to listen on.
    pub addr: String,
    /// Render jobs run at once.
    pub workers: usize,
    /// Hierarchy cache bound in MB.
    pub cache_mb: u64,
    /// How long running jobs may go on after SIGTERM before they are cancelled.
    pub shutdown_grace: Duration,
    /// Request and job limits.
    pub limits: Limits,
    /// Where uploaded scenes and renders are kept across restarts; `None` keeps them in memory.
    pub data_dir: Option<PathBuf>,
    /// The API keys every route but `/healthz` wants; `None` leaves the service open.
    pub api_keys: Option<ApiKeys>,
    /// Log one JSON object a line instead of text.
    pub log_json: bool,
}

/// Three quarters of the machine's memory, in MB (16384 when it cannot be read).
pub fn default_memory_mb() -> usize {
    crate::memory::machine_memory().map_or(16_384, |b| b / 1_000_000 / 4 * 3)
}

/// One worker on two cores or fewer (the solver is parallel itself), else half the cores.
pub fn default_workers() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores <= 2 {
        1
    } else {
        cores / 2
    }
}

impl Config {
    /// What one job may hold: the per-job limit, or its share of the service's budget beside
    /// the cache and the finished images, whichever is less. `Err` when the budget leaves the jobs nothing.
    pub fn job_memory_mb(&self) -> Result<usize, String> {
        let cache = usize::try_from(self.cache_mb).unwrap_or(usize::MAX);
        let finished = usize::try_from(self.limits.finished_bytes / 1_000_000).unwrap_or(usize::MAX);
        let left = self.limits.max_memory_mb.saturating_sub(cache).saturating_sub(finished);
        let share = left / self.workers.max(1);
        if share < 16 {
            return Err(format!(
                "the service's memory budget ({} MB, --max-memory-mb) leaves {share} MB a render beside the \
                 {cache} MB cache, {finished} MB of finished images and {} workers: raise it, or lower \
                 --cache-mb, --finished-mb or --workers",
                self.limits.max_memory_mb, self.workers
            ));
        }
        Ok(self.limits.max_job_memory_mb.min(share))
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            addr: "127.0.0.1:8080".into(),
            workers: default_workers(),
            cache_mb: 512,
            shutdown_grace: Duration::from_secs(10),
            limits: Limits::default(),
            data_dir: None,
            api_keys: None,
            log_json: false,
        }
    }
}
