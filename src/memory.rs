//! The process's heap, counted: a global allocator that keeps the bytes in use, so that a
//! render can check the whole process against a budget at its checkpoints (every few thousand
//! links, every gather, every row of pixels) besides its own estimate of what it holds. Rust
//! aborts the process when an allocation fails, so a render must stop before the machine is
//! out of memory, not after: large allocations are bounded beforehand (the solver counts its
//! links as it makes them and checks expansions before it allocates them), and the counted heap
//! catches what the estimates miss.
//!
//! The `trirad` binary installs [`CountingAlloc`]; a program that does not gets `None` from
//! [`heap_in_use`] and only the per-render estimates apply.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static IN_USE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static INSTALLED: AtomicBool = AtomicBool::new(false);
/// The process budget in bytes; 0 is none.
static BUDGET: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, counting the bytes it holds.
pub struct CountingAlloc;

// SAFETY: every call is forwarded to `System` unchanged; the counters are only statistics.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract for `layout` is `System`'s.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            added(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as for `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            added(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, that is from `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) };
        IN_USE.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `dealloc`, and `new_size` is the caller's to keep valid.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            IN_USE.fetch_sub(layout.size(), Ordering::Relaxed);
            added(new_size);
        }
        p
    }
}

#[inline]
fn added(bytes: usize) {
    let now = IN_USE.fetch_add(bytes, Ordering::Relaxed) + bytes;
    // Read first: the peak rarely moves, and a write per allocation would bounce its cache line
    // between the cores.
    if now > PEAK.load(Ordering::Relaxed) {
        PEAK.fetch_max(now, Ordering::Relaxed);
    }
    if !INSTALLED.load(Ordering::Relaxed) {
        INSTALLED.store(true, Ordering::Relaxed);
    }
}

/// Bytes of heap the process holds, when [`CountingAlloc`] is its allocator.
pub fn heap_in_use() -> Option<usize> {
    INSTALLED.load(Ordering::Relaxed).then(|| IN_USE.load(Ordering::Relaxed))
}

/// The most heap the process has held, when [`CountingAlloc`] is its allocator.
pub fn heap_peak() -> Option<usize> {
    INSTALLED.load(Ordering::Relaxed).then(|| PEAK.load(Ordering::Relaxed))
}

/// Start a new high-water mark at the heap in use now (for measuring one piece of work).
pub fn reset_peak() {
    PEAK.store(IN_USE.load(Ordering::Relaxed), Ordering::Relaxed);
}

/// Set the process budget (`None`: no budget) that [`over_budget`] checks.
pub fn set_process_budget(bytes: Option<usize>) {
    BUDGET.store(bytes.unwrap_or(0), Ordering::Relaxed);
}

/// The process budget in bytes, when one is set.
pub fn process_budget() -> Option<usize> {
    let budget = BUDGET.load(Ordering::Relaxed);
    (budget > 0).then_some(budget)
}

/// The process budget in megabytes (10^6 bytes), when one is set and the heap is counted, and
/// the heap is past it.
pub fn over_budget() -> Option<usize> {
    let budget = BUDGET.load(Ordering::Relaxed);
    let used = heap_in_use()?;
    (budget > 0 && used > budget).then_some(budget / 1_000_000)
}

/// The machine's memory in bytes, from `/proc/meminfo` (Linux), if it says.
pub fn machine_memory() -> Option<usize> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}
