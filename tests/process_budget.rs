//! The process-wide memory budget: with the heap counted, a render that
//! finds the process past its budget stops at its next checkpoint with an error naming it,
//! and the process goes on.

use trirad::memory::{heap_in_use, set_process_budget, CountingAlloc};
use trirad::pipeline::{render_scene, RenderError, RenderSettings};
use trirad::solver::{Quality, Silent, SolveError};

#[global_allocator]
static ALLOCATOR: CountingAlloc = CountingAlloc;

#[test]
fn a_render_past_the_process_budget_stops_with_an_error_naming_it() {
    let scene = trirad::bench::scale::scale_scene(4_000);
    let settings =
        RenderSettings { width: 32, height: 32, params: Quality::Draft.params(), ..Default::default() };
    let free = render_scene(&scene, &settings, &Silent).expect("the render fits without a budget");
    assert!(free.stats.triples > 100_000, "a render of some size: {} triples", free.stats.triples);
    // 20 MB over what the process holds now: the render's links pass it.
    let now = heap_in_use().expect("the counting allocator is installed");
    set_process_budget(Some(now + 20_000_000));
    let stopped = render_scene(&scene, &settings, &Silent);
    set_process_budget(None);
    match stopped {
        Err(RenderError::Solve(SolveError::ProcessMemory { limit })) => {
            assert_eq!(limit, (now + 20_000_000) / 1_000_000);
            let message = SolveError::ProcessMemory { limit }.to_string();
            assert!(message.contains(&format!("{limit} MB")), "{message}");
        }
        other => {
            panic!("expected the process budget to stop the render, got {:?}", other.map(|o| o.stats.triples))
        }
    }
    // Nothing is left over: the same render succeeds again without the budget.
    let again = render_scene(&scene, &settings, &Silent).expect("the process goes on");
    assert_eq!(again.stats.triples, free.stats.triples);
}
