//! A job's progress as clients see it: one fraction for the whole job that never decreases,
//! the phase it is in and, while refining, which pass.
//!
//! The solver reports a fraction per phase, and its phases repeat: each refinement pass is
//! refine then gather, and the view follows. The whole job is laid out as those stages in turn,
//! each with a share of the bar; reports arriving out of order (from several threads) or a
//! phase ending early never move it back.

use serde::{Deserialize, Serialize};

use crate::solver::Phase;

/// The phase of a job, as `progress.phase` says it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobPhase {
    /// Waiting for a worker.
    Queued,
    /// Importing the scene.
    Load,
    /// Refining the interaction hierarchy.
    Refine,
    /// Gathering light over the links.
    Gather,
    /// Computing the image.
    Image,
}

impl From<Phase> for JobPhase {
    fn from(p: Phase) -> JobPhase {
        match p {
            Phase::Load => JobPhase::Load,
            Phase::Refine => JobPhase::Refine,
            Phase::Gather => JobPhase::Gather,
            Phase::Image => JobPhase::Image,
        }
    }
}

/// `progress` of a render's status.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ProgressView {
    /// The phase the job is in.
    pub phase: JobPhase,
    /// Fraction of the whole job done, 0..=1; never decreases.
    pub fraction: f32,
    /// The refinement pass (from 1) while refining or gathering.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass: Option<u32>,
}

impl ProgressView {
    /// A job not yet on a worker.
    pub fn queued() -> ProgressView {
        ProgressView { phase: JobPhase::Queued, fraction: 0.0, pass: None }
    }
}

/// Share of the bar of all refinement (the view takes the rest).
const REFINE_SHARE: f32 = 0.55;
/// Share of the bar of all gathering.
const GATHER_SHARE: f32 = 0.05;

/// Turns the solver's per-phase reports into a [`ProgressView`].
#[derive(Clone, Debug)]
pub struct JobProgressModel {
    passes: u32,
    pass: u32,
    last: Option<Phase>,
    view: ProgressView,
}

impl JobProgressModel {
    /// A model of a solve of `passes` refinement passes followed by the view.
    pub fn new(passes: u32) -> JobProgressModel {
        JobProgressModel { passes: passes.max(1), pass: 0, last: None, view: ProgressView::queued() }
    }

    /// Take one report; returns the view when it changed enough to tell subscribers (a new
    /// phase or pass, a step of at least 1%, or the end of a phase).
    pub fn report(&mut self, phase: Phase, fraction: f32) -> Option<ProgressView> {
        let f = if fraction.is_finite() { fraction.clamp(0.0, 1.0) } else { 0.0 };
        match (self.last, phase) {
            // Gathering ends each pass: a refine after it starts the next one.
            (Some(Phase::Gather), Phase::Refine) => self.pass = (self.pass + 1).min(self.passes - 1),
            // A gather with no refinement before it (a re-light from the cache) is the last one.
            (None | Some(Phase::Load), Phase::Gather) => self.pass = self.passes - 1,
            _ => {}
        }
        self.last = Some(phase);
        let per_pass = (REFINE_SHARE + GATHER_SHARE) / self.passes as f32;
        let base = per_pass * self.pass as f32;
        let refine = REFINE_SHARE / self.passes as f32;
        let whole = match phase {
            Phase::Load => 0.0,
            Phase::Refine => base + refine * f,
            Phase::Gather => base + refine + (per_pass - refine) * f,
            Phase::Image => REFINE_SHARE + GATHER_SHARE + (1.0 - REFINE_SHARE - GATHER_SHARE) * f,
        };
        let next = ProgressView {
            phase: phase.into(),
            fraction: whole.max(self.view.fraction),
            pass: matches!(phase, Phase::Refine | Phase::Gather).then_some(self.pass + 1),
        };
        let changed = next.phase != self.view.phase
            || next.pass != self.view.pass
            || next.fraction - self.view.fraction >= 0.01
            || (f == 1.0 && next.fraction > self.view.fraction);
        if changed {
            self.view = next.clone();
        }
        changed.then_some(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fractions a sequence of reports produces.
    fn run(passes: u32, reports: &[(Phase, f32)]) -> Vec<ProgressView> {
        let mut m = JobProgressModel::new(passes);
        reports.iter().filter_map(|&(p, f)| m.report(p, f)).collect()
    }

    #[test]
    fn two_passes_and_a_view_climb_to_one_without_going_back() {
        let mut reports = Vec::new();
        for _ in 0..2 {
            // Refinement without glossy reflectors stops at half its fraction.
            reports.extend((0..=10).map(|i| (Phase::Refine, 0.05 * i as f32)));
            reports.extend((0..=10).map(|i| (Phase::Gather, 0.1 * i as f32)));
        }
        reports.extend((0..=10).map(|i| (Phase::Image, 0.1 * i as f32)));
        let views = run(2, &reports);
        assert!(views.windows(2).all(|w| w[1].fraction >= w[0].fraction), "{views:?}");
        let last = views.last().map(|v| (v.phase, v.fraction));
        assert_eq!(last, Some((JobPhase::Image, 1.0)));
        let passes: Vec<u32> = views.iter().filter_map(|v| v.pass).collect();
        assert!(passes.contains(&1) && passes.contains(&2) && !passes.contains(&3), "{passes:?}");
        // The second pass's refinement starts above where the first pass's gather ended.
        let second = views.iter().find(|v| v.pass == Some(2)).map_or(0.0, |v| v.fraction);
        assert!(second >= 0.3, "{second}");
    }

    #[test]
    fn reports_out_of_order_never_lower_the_fraction() {
        let views = run(2, &[(Phase::Refine, 0.4), (Phase::Refine, 0.2), (Phase::Refine, 0.45)]);
        assert!(views.windows(2).all(|w| w[1].fraction >= w[0].fraction), "{views:?}");
        assert!(views.iter().all(|v| v.fraction <= 0.55 / 2.0 * 0.45 + 1e-6));
    }

    #[test]
    fn a_relight_gathers_as_the_last_pass_then_draws() {
        let views = run(2, &[(Phase::Gather, 0.0), (Phase::Gather, 1.0), (Phase::Image, 0.5)]);
        assert_eq!(views[0].pass, Some(2));
        assert!((views[1].fraction - 0.6).abs() < 1e-6, "{views:?}");
        assert_eq!(views[2].phase, JobPhase::Image);
        assert!(views[2].pass.is_none());
    }
}
