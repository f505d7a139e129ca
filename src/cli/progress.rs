//! `--progress` on stderr for the commands that compute.

use std::io::IsTerminal;

use trirad::solver::{Phase, Progress};

/// `--progress` on stderr: a bar on a terminal; elsewhere (a log, a CI job) plain lines, one
/// when a phase begins and at most one per tenth of it, which a log can keep.
pub struct StderrProgress {
    sink: Option<ProgressSink>,
    run: parking_lot::Mutex<PhaseRun>,
}

enum ProgressSink {
    Bar(indicatif::ProgressBar),
    Lines,
}

impl StderrProgress {
    /// Reports go nowhere unless `on`.
    pub fn new(on: bool) -> StderrProgress {
        let sink = on.then(|| {
            if std::io::stderr().is_terminal() {
                ProgressSink::Bar(progress_bar())
            } else {
                ProgressSink::Lines
            }
        });
        StderrProgress { sink, run: parking_lot::Mutex::new(PhaseRun::default()) }
    }

    /// Leave the last state on stderr, ended by a newline, before anything else is printed.
    pub fn finish(&self, completed: bool) {
        let run = self.run.lock();
        match &self.sink {
            None => {}
            Some(ProgressSink::Bar(bar)) => {
                if completed {
                    bar.finish();
                } else {
                    bar.abandon();
                }
                // indicatif leaves the cursor at the end of the bar, where the next line would go.
                eprintln!();
            }
            // The last reports of a phase may fall inside a tenth already printed.
            Some(ProgressSink::Lines) if run.reported > run.printed => print_progress_line(&run),
            Some(ProgressSink::Lines) => {}
        }
    }
}

impl Progress for StderrProgress {
    fn report(&self, phase: Phase, fraction: f32) {
        let Some(sink) = &self.sink else { return };
        if fraction.is_nan() {
            return;
        }
        // Printed under the lock, so that lines from several threads come out in order.
        let mut run = self.run.lock();
        let Some(step) = run.advance(phase, fraction.clamp(0.0, 1.0)) else { return };
        match sink {
            ProgressSink::Bar(bar) => {
                // The ticker draws a new position, but a new label draws at once: set last, it
                // is drawn over its own phase's position, not over the last phase's.
                bar.set_position((run.reported * PROGRESS_BAR_STEPS as f32).round() as u64);
                if step == Step::Began {
                    bar.set_message(run.label());
                }
            }
            ProgressSink::Lines if step != Step::Advanced => print_progress_line(&run),
            ProgressSink::Lines => {}
        }
    }
}

/// Positions of the bar: finer than a terminal's width.
const PROGRESS_BAR_STEPS: u64 = 1000;

fn progress_bar() -> indicatif::ProgressBar {
    let style = indicatif::ProgressStyle::with_template("{msg:<16} [{bar:40}] {percent:>3}%  {elapsed}")
        // A constant template: the default style only if indicatif ever refuses it.
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
    let bar = indicatif::ProgressBar::new(PROGRESS_BAR_STEPS).with_style(style);
    // Drawn by the ticker, the elapsed time moves during a long gather that reports nothing.
    bar.enable_steady_tick(std::time::Duration::from_millis(100));
    bar
}

fn print_progress_line(run: &PhaseRun) {
    eprintln!("progress: {} {}%", run.label(), (run.reported * 100.0).floor() as u32);
}

/// The phase being reported, how far it has got and where its last line was. Reports come
/// from worker threads, a late one with less done than an earlier one; the solver also goes
/// through a phase more than once (a first refinement and its gather weigh the second), so
/// each run of a phase counts.
#[derive(Default)]
struct PhaseRun {
    phase: Option<Phase>,
    /// Runs begun of each phase, by [`phase_index`].
    runs: [u32; 4],
    /// The highest fraction reported in this run.
    reported: f32,
    /// The fraction of the last line due in this run.
    printed: f32,
}

/// What a report changed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Step {
    /// A run of a phase began: a line is due.
    Began,
    /// The run passed into a tenth that has no line yet: a line is due.
    NextTenth,
    /// The run got further within a tenth that has a line.
    Advanced,
}

impl PhaseRun {
    /// Take a report in; `None` when it tells nothing new (less done than already reported).
    fn advance(&mut self, phase: Phase, fraction: f32) -> Option<Step> {
        if self.phase != Some(phase) {
            self.phase = Some(phase);
            self.runs[phase_index(phase)] += 1;
            self.reported = fraction;
            self.printed = fraction;
            return Some(Step::Began);
        }
        if fraction <= self.reported {
            return None;
        }
        self.reported = fraction;
        let tenth = |f: f32| (f * 10.0).floor() as u32;
        if tenth(fraction) > tenth(self.printed) {
            self.printed = fraction;
            Some(Step::NextTenth)
        } else {
            Some(Step::Advanced)
        }
    }

    /// The phase's name, with the run's number from the second run on.
    fn label(&self) -> String {
        let Some(phase) = self.phase else { return String::new() };
        let name = phase_name(phase);
        match self.runs[phase_index(phase)] {
            0 | 1 => name.to_string(),
            n => format!("{name}, pass {n}"),
        }
    }
}

fn phase_index(phase: Phase) -> usize {
    match phase {
        Phase::Load => 0,
        Phase::Refine => 1,
        Phase::Gather => 2,
        Phase::Image => 3,
    }
}

fn phase_name(phase: Phase) -> &'static str {
    match phase {
        Phase::Load => "load",
        Phase::Refine => "refine",
        Phase::Gather => "gather",
        Phase::Image => "image",
    }
}

#[cfg(test)]
mod tests {
    use super::{PhaseRun, Step};
    use trirad::solver::Phase;

    #[test]
    fn a_phase_run_takes_no_late_report_and_wants_a_line_per_tenth() {
        let mut run = PhaseRun::default();
        assert_eq!(run.advance(Phase::Refine, 0.05), Some(Step::Began));
        assert_eq!(run.advance(Phase::Refine, 0.08), Some(Step::Advanced));
        assert_eq!(run.advance(Phase::Refine, 0.31), Some(Step::NextTenth));
        assert_eq!(run.advance(Phase::Refine, 0.2), None, "a late report with less done");
        assert_eq!(run.advance(Phase::Refine, 0.31), None, "nothing new");
        assert_eq!(run.advance(Phase::Refine, 0.39), Some(Step::Advanced));
        assert_eq!((run.reported, run.printed), (0.39, 0.31));
        assert_eq!(run.advance(Phase::Refine, 1.0), Some(Step::NextTenth));
        assert_eq!(run.label(), "refine");
    }

    #[test]
    fn a_phase_gone_through_again_is_a_new_run_that_says_so() {
        let mut run = PhaseRun::default();
        run.advance(Phase::Refine, 1.0);
        assert_eq!(run.advance(Phase::Gather, 0.5), Some(Step::Began));
        assert_eq!(run.advance(Phase::Refine, 0.0), Some(Step::Began));
        assert_eq!(run.label(), "refine, pass 2");
        assert_eq!(run.advance(Phase::Refine, 0.15), Some(Step::NextTenth));
    }
}
