//! What "solved" means when backends are compared (`ctp compare`, suites):
//! the run converged, its result is verified, and its objective is within a
//! relative tolerance of the best objective any backend found on the same
//! case. A run that converged to a worse local optimum is reported as such
//! ([`Verdict::WorseOptimum`]), not counted as solved: on nonconvex problems
//! such as these trajectory NLPs a backend that stops at a worse stationary
//! point has not solved the problem as well as the others (the practice of
//! Dolan and Moré's profiles with a quality requirement, e.g. Beiranvand,
//! Hare and Lucet, "Best practices for comparing optimization algorithms",
//! Optimization and Engineering 18, 2017, section 4).
//!
//! Two modes of comparison ([`Mode`]): the pipeline mode (every backend runs
//! the whole pipeline: coarse grids, refinement, the check: each backend's
//! own iterates decide where refinement adds rows, so backends solve
//! different sequences of NLPs), and the single-NLP mode
//! ([`crate::single`]: every backend solves exactly one and the same NLP,
//! and the NLP's own verdict is reported apart from the mission check).

use serde::{Deserialize, Serialize};

/// Default relative objective tolerance of the quality rule.
pub const OBJECTIVE_RTOL: f64 = 1e-4;

/// How backends are compared.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The whole pipeline per backend (multiresolution, refinement, the
    /// check): solved = converged, the fine-grid check holds, and the
    /// objective is near the best.
    #[default]
    Pipeline,
    /// One NLP for every backend (the final grid from the first guess, no
    /// coarse grids, no refinement): solved = the NLP's own verdict
    /// (converged) and its objective near the best; the mission check is
    /// reported apart.
    SingleNlp,
}

impl Mode {
    /// `true` for [`Mode::Pipeline`] (serde's skip test).
    pub fn is_pipeline(&self) -> bool {
        *self == Mode::Pipeline
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mode::Pipeline => "pipeline",
            Mode::SingleNlp => "single_nlp",
        })
    }
}

/// The comparison verdict of one run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Converged, verified, objective within the tolerance of the best.
    Solved,
    /// Converged and verified, but the objective is worse than the best by
    /// more than the tolerance: a worse local optimum.
    WorseOptimum,
    /// Not converged or not verified; the label says why (a status such as
    /// `iteration_limit`, `check_fails`, `evaluation_budget`, `missing`).
    Failed(String),
}

impl Verdict {
    /// The label used in tables and in `failures` maps.
    pub fn label(&self) -> &str {
        match self {
            Verdict::Solved => "solved",
            Verdict::WorseOptimum => "worse_optimum",
            Verdict::Failed(s) => s,
        }
    }
    /// Counted as solved.
    pub fn is_solved(&self) -> bool {
        *self == Verdict::Solved
    }
}

/// `(j - best) / |best|` (`j - best` when `best` is 0): how much worse `j`
/// is than the best objective, relative.
pub fn relative_gap(j: f64, best: f64) -> f64 {
    if best == 0.0 {
        j - best
    } else {
        (j - best) / best.abs()
    }
}

/// The best objective among the candidates that count (`None` when none).
pub fn best_objective(candidates: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    candidates
        .into_iter()
        .flatten()
        .filter(|j| j.is_finite())
        .fold(None, |b: Option<f64>, j| Some(b.map_or(j, |b| b.min(j))))
}

/// The verdict of a run that converged and was verified (`ok`) with
/// objective `j`, against the case's best objective: solved within `rtol`,
/// else a worse optimum; a run that is not `ok` gets `failure`.
pub fn verdict(ok: bool, j: Option<f64>, best: Option<f64>, rtol: f64, failure: &str) -> Verdict {
    match (ok, j, best) {
        (true, Some(j), Some(best)) if relative_gap(j, best) <= rtol => Verdict::Solved,
        (true, Some(_), Some(_)) => Verdict::WorseOptimum,
        _ => Verdict::Failed(failure.to_string()),
    }
}

/// Median of `v` (NaN if empty).
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_by_hand() {
        assert_eq!(best_objective([Some(2.0), None, Some(1.0)]), Some(1.0));
        assert_eq!(best_objective([None, Some(f64::NAN)]), None);
        assert!((relative_gap(1.01, 1.0) - 0.01).abs() < 1e-15);
        assert_eq!(relative_gap(0.5, 0.0), 0.5);
        let b = Some(1.0);
        assert_eq!(verdict(true, Some(1.00005), b, 1e-4, "x"), Verdict::Solved);
        assert_eq!(
            verdict(true, Some(1.001), b, 1e-4, "x"),
            Verdict::WorseOptimum
        );
        assert_eq!(
            verdict(false, Some(1.0), b, 1e-4, "stalled"),
            Verdict::Failed("stalled".into())
        );
        // negative objectives: relative to |best|
        assert_eq!(
            verdict(true, Some(-0.99), Some(-1.0), 1e-4, "x"),
            Verdict::WorseOptimum
        );
        assert_eq!(Verdict::WorseOptimum.label(), "worse_optimum");
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
