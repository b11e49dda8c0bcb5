//! The interface shared by every backend.

use ctp_autodiff::Nlp;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// KKT conditions hold within the tolerances (feasible and stationary).
    Converged,
    /// Converged to a point that minimizes the constraint violation but is
    /// not feasible: the problem is (locally) infeasible.
    LocallyInfeasible,
    /// Iteration limit reached.
    IterationLimit,
    /// Time limit reached.
    TimeLimit,
    /// No further progress possible (step too small, line search failed).
    Stalled,
    /// The functions returned NaN or infinity and no recovery was possible.
    EvaluationError,
    /// A count of the evaluation budget ([`Settings::budget`]) was used up.
    EvaluationLimit,
}

impl Status {
    /// `true` only for [`Status::Converged`].
    pub fn is_success(self) -> bool {
        self == Status::Converged
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            Status::Converged => "converged",
            Status::LocallyInfeasible => "locally infeasible",
            Status::IterationLimit => "iteration limit",
            Status::TimeLimit => "time limit",
            Status::Stalled => "stalled",
            Status::EvaluationError => "evaluation error",
            Status::EvaluationLimit => "evaluation limit",
        };
        f.write_str(s)
    }
}

/// One row of the iteration history; the same shape for every backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterRecord {
    /// Iteration number (0 = starting point).
    pub iter: usize,
    /// Objective value.
    pub objective: f64,
    /// Largest constraint / bound violation (unscaled rows).
    pub primal_infeasibility: f64,
    /// Infinity norm of the gradient of the Lagrangian.
    pub dual_infeasibility: f64,
    /// Step length taken to reach this iterate (0 for iteration 0).
    pub step_length: f64,
    /// Penalty parameter (SQP merit, ALM) or barrier parameter (Ipopt).
    pub penalty: f64,
    /// Seconds since the solve started.
    pub elapsed_s: f64,
}

/// Counts of evaluations and the split of time.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalStats {
    /// Objective evaluations.
    pub objective: usize,
    /// Gradient evaluations.
    pub gradient: usize,
    /// Constraint evaluations.
    pub constraints: usize,
    /// Jacobian evaluations.
    pub jacobian: usize,
    /// Hessian evaluations.
    pub hessian: usize,
    /// Seconds spent in function and derivative evaluations.
    pub eval_time_s: f64,
    /// Seconds spent in linear algebra / subproblem solves (total minus
    /// evaluation time).
    pub linalg_time_s: f64,
    /// Wall time of the whole solve.
    pub total_time_s: f64,
}

impl EvalStats {
    /// The five counts in [`EvalBudget::KINDS`] order.
    pub fn counts(&self) -> [usize; 5] {
        [
            self.objective,
            self.gradient,
            self.constraints,
            self.jacobian,
            self.hessian,
        ]
    }
}

/// A budget of evaluations per kind (`None`: no limit on that kind), the
/// same for every backend ([`Settings::budget`]).
///
/// A backend stops once a count has *reached* its limit: the built-in ones
/// and the adapters under `backends/` test the counts at their iteration
/// boundaries (or before each evaluation) and return the current iterate
/// with [`Status::EvaluationLimit`]; any other registered backend runs
/// behind [`crate::budget::Enforced`], which answers every evaluation past
/// a limit with NaN (so that the backend gives up) and reports the same
/// status. How far each backend may go past a limit is in
/// docs/options.md.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalBudget {
    /// Objective evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<usize>,
    /// Gradient evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gradient: Option<usize>,
    /// Constraint (row value) evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constraints: Option<usize>,
    /// Jacobian evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jacobian: Option<usize>,
    /// Hessian evaluations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hessian: Option<usize>,
}

impl EvalBudget {
    /// The kinds, in the order of [`EvalStats::counts`].
    pub const KINDS: [&'static str; 5] = [
        "objective",
        "gradient",
        "constraints",
        "jacobian",
        "hessian",
    ];

    /// No limit on any kind.
    pub fn is_unlimited(&self) -> bool {
        self.limits().iter().all(Option::is_none)
    }

    /// The limits in [`EvalBudget::KINDS`] order.
    pub fn limits(&self) -> [Option<usize>; 5] {
        [
            self.objective,
            self.gradient,
            self.constraints,
            self.jacobian,
            self.hessian,
        ]
    }

    fn from_limits(l: [Option<usize>; 5]) -> Self {
        let [objective, gradient, constraints, jacobian, hessian] = l;
        Self {
            objective,
            gradient,
            constraints,
            jacobian,
            hessian,
        }
    }

    /// The kinds whose `counts` are above their limit, by name.
    pub fn exceeded(&self, counts: &[usize; 5]) -> Vec<&'static str> {
        (0..5)
            .filter(|&k| self.limits()[k].is_some_and(|l| counts[k] > l))
            .map(|k| Self::KINDS[k])
            .collect()
    }

    /// The first kind whose count in `stats` has reached its limit (no
    /// further evaluation of it is allowed), if any.
    pub fn reached(&self, stats: &EvalStats) -> Option<&'static str> {
        self.reached_counts(&stats.counts())
    }

    /// [`EvalBudget::reached`] on the counts in [`EvalBudget::KINDS`] order.
    pub fn reached_counts(&self, counts: &[usize; 5]) -> Option<&'static str> {
        (0..5)
            .find(|&k| self.limits()[k].is_some_and(|l| counts[k] >= l))
            .map(|k| Self::KINDS[k])
    }

    /// What is left after `used` evaluations (in [`EvalBudget::KINDS`]
    /// order): each limit minus its count, at least 0.
    pub fn remaining(&self, used: &[usize; 5]) -> EvalBudget {
        let l = self.limits();
        Self::from_limits(std::array::from_fn(|k| {
            l[k].map(|l| l.saturating_sub(used[k]))
        }))
    }

    /// `objective 500, jacobian 200` (the limited kinds), or `unlimited`.
    pub fn describe(&self) -> String {
        let parts: Vec<String> = (0..5)
            .filter_map(|k| self.limits()[k].map(|l| format!("{} {l}", Self::KINDS[k])))
            .collect();
        if parts.is_empty() {
            "unlimited".into()
        } else {
            parts.join(", ")
        }
    }

    /// The message of a stop at the budget: `evaluation limit: jacobian
    /// 200 of 200 (budget: ...)`.
    pub fn stop_message(&self, kind: &str, stats: &EvalStats) -> String {
        let k = Self::KINDS.iter().position(|n| *n == kind).unwrap_or(0);
        format!(
            "evaluation limit: {kind} evaluations {} of {} (budget: {})",
            stats.counts()[k],
            self.limits()[k].unwrap_or(0),
            self.describe()
        )
    }
}

impl std::str::FromStr for EvalBudget {
    type Err = String;
    /// `KIND=N[,KIND=N...]` with the kinds of [`EvalBudget::KINDS`]
    /// (`objective=500,jacobian=200`); `N` is a positive integer.
    fn from_str(s: &str) -> Result<Self, String> {
        let mut l = [None; 5];
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (kind, n) = part.split_once('=').ok_or_else(|| {
                format!(
                    "`{part}`: expected KIND=N with KIND one of {}",
                    Self::KINDS.join(", ")
                )
            })?;
            let kind = kind.trim();
            let k = Self::KINDS.iter().position(|x| *x == kind).ok_or_else(|| {
                format!(
                    "unknown evaluation kind `{kind}` (known: {})",
                    Self::KINDS.join(", ")
                )
            })?;
            let n: usize = n.trim().parse().ok().filter(|&n| n > 0).ok_or_else(|| {
                format!("{kind}: expected a positive integer, got `{}`", n.trim())
            })?;
            l[k] = Some(n);
        }
        if l.iter().all(Option::is_none) {
            return Err(format!(
                "empty evaluation budget: give KIND=N with KIND one of {}",
                Self::KINDS.join(", ")
            ));
        }
        Ok(Self::from_limits(l))
    }
}

/// The result of a solve.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Outcome {
    /// Backend name (`sqp`, `ipopt`, `alm`).
    pub solver: String,
    /// Why it stopped.
    pub status: Status,
    /// Final point.
    pub x: Vec<f64>,
    /// Constraint multipliers (sign: Lagrangian `f + lambda^T g`).
    pub lambda: Vec<f64>,
    /// Bound multipliers (`z_u - z_l` combined: Lagrangian `+ z^T x`).
    pub z: Vec<f64>,
    /// Objective at `x`.
    pub objective: f64,
    /// Largest violation of constraint rows and bounds at `x`.
    pub max_violation: f64,
    /// Infinity norm of the gradient of the Lagrangian at `x`.
    pub kkt_residual: f64,
    /// Number of iterations.
    pub iterations: usize,
    /// History, one record per iteration.
    pub history: Vec<IterRecord>,
    /// Evaluation counts and timing.
    pub stats: EvalStats,
    /// Free-form message from the backend (e.g. why it stalled).
    pub message: String,
    /// Backend-specific per-solve counters by name (for example the SQP's
    /// `elastic_qps` or `feasibility_steps`); empty when a backend keeps
    /// none. Tests and reports read these, never log text.
    #[serde(default)]
    pub counters: std::collections::BTreeMap<String, u64>,
}

/// Errors a backend can return before or instead of solving.
#[derive(Debug, Error)]
pub enum SolverError {
    /// A setting is out of range.
    #[error("invalid setting `{name}`: {reason}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The backend is not compiled in or not known.
    #[error("{0}")]
    Unavailable(String),
    /// The problem has inconsistent sizes or bounds.
    #[error("invalid problem: {0}")]
    InvalidProblem(String),
    /// A backend-internal failure (e.g. the QP solver could not be set up).
    #[error("{backend} failed: {reason}")]
    Internal {
        /// Backend name.
        backend: &'static str,
        /// What happened.
        reason: String,
    },
}

/// How the SQP and ALM obtain second derivatives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HessianMode {
    /// Exact Hessian of the Lagrangian (with inertia correction).
    Exact,
    /// Damped BFGS (Powell) quasi-Newton approximation.
    DampedBfgs,
}

/// Settings shared by every backend. Build with [`Settings::default`] and the
/// `with_*` methods, then [`Settings::validate`] (every backend validates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Tolerance on the largest constraint violation (problem units).
    pub feasibility_tol: f64,
    /// Tolerance on the (scaled) KKT stationarity residual.
    pub optimality_tol: f64,
    /// Iteration limit (for ALM: of the inner iterations over the solve).
    pub max_iterations: usize,
    /// Wall-time limit in seconds.
    pub time_limit_s: f64,
    /// 0 = silent, 1 = iteration table, 2 = debug.
    pub print_level: u8,
    /// Start from the given multipliers (`lambda0`, `z0`) as well as `x0`.
    pub warm_start: bool,
    /// Hessian mode for SQP / ALM.
    pub hessian: HessianMode,
    /// Backend-specific options (e.g. Ipopt's `("mu_strategy", "adaptive")`),
    /// read through the backend's table in [`crate::options`]: an unknown key
    /// or a bad value is an error from `check_settings` and `solve`.
    pub options: Vec<(String, String)>,
    /// Evaluation budget (default: unlimited). Every backend stops with
    /// [`Status::EvaluationLimit`] once a count reaches its limit.
    #[serde(default, skip_serializing_if = "EvalBudget::is_unlimited")]
    pub budget: EvalBudget,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            feasibility_tol: 1e-6,
            optimality_tol: 1e-6,
            max_iterations: 500,
            time_limit_s: 600.0,
            print_level: 0,
            warm_start: false,
            hessian: HessianMode::Exact,
            options: Vec::new(),
            budget: EvalBudget::default(),
        }
    }
}

impl Settings {
    /// Set the feasibility tolerance.
    pub fn with_feasibility_tol(mut self, v: f64) -> Self {
        self.feasibility_tol = v;
        self
    }
    /// Set the optimality tolerance.
    pub fn with_optimality_tol(mut self, v: f64) -> Self {
        self.optimality_tol = v;
        self
    }
    /// Set the iteration limit.
    pub fn with_max_iterations(mut self, v: usize) -> Self {
        self.max_iterations = v;
        self
    }
    /// Set the time limit in seconds.
    pub fn with_time_limit(mut self, v: f64) -> Self {
        self.time_limit_s = v;
        self
    }
    /// Set the print level.
    pub fn with_print_level(mut self, v: u8) -> Self {
        self.print_level = v;
        self
    }
    /// Set the Hessian mode.
    pub fn with_hessian(mut self, v: HessianMode) -> Self {
        self.hessian = v;
        self
    }
    /// Set the evaluation budget.
    pub fn with_budget(mut self, v: EvalBudget) -> Self {
        self.budget = v;
        self
    }
    /// Add a backend-specific option.
    pub fn with_option(mut self, k: impl Into<String>, v: impl Into<String>) -> Self {
        self.options.push((k.into(), v.into()));
        self
    }

    /// Check every field; the error names the field.
    pub fn validate(&self) -> Result<(), SolverError> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SolverError::InvalidSetting {
                    name,
                    reason: format!("must be a positive finite number, got {v}"),
                })
            }
        };
        pos("feasibility_tol", self.feasibility_tol)?;
        pos("optimality_tol", self.optimality_tol)?;
        if self.time_limit_s.is_nan() || self.time_limit_s <= 0.0 {
            return Err(SolverError::InvalidSetting {
                name: "time_limit_s",
                reason: format!("must be positive, got {}", self.time_limit_s),
            });
        }
        if let Some(k) = (0..5).find(|&k| self.budget.limits()[k] == Some(0)) {
            return Err(SolverError::InvalidSetting {
                name: "budget",
                reason: format!("the {} limit must be at least 1", EvalBudget::KINDS[k]),
            });
        }
        if self.max_iterations == 0 {
            return Err(SolverError::InvalidSetting {
                name: "max_iterations",
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// A warm start: multipliers from an earlier solve (same sizes as the NLP).
#[derive(Clone, Debug, Default)]
pub struct WarmStart {
    /// Constraint multipliers.
    pub lambda: Vec<f64>,
    /// Bound multipliers.
    pub z: Vec<f64>,
}

/// A solver backend. Backends are stateless between solves (any cache is
/// local to a call), so a `&dyn Solver` can be shared.
pub trait Solver: Send + Sync {
    /// Short name: `sqp`, `ipopt`, `alm`.
    fn name(&self) -> &'static str;
    /// Solve `nlp` from `nlp.initial_point()` (and `warm` multipliers when
    /// `settings.warm_start`).
    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError>;
    /// Check `settings` (including the backend's own options) before any
    /// solve, so that a bad value is reported up front.
    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()
    }
    /// `true` when the backend stops by itself at [`Settings::budget`]
    /// (returning [`Status::EvaluationLimit`] and its current iterate);
    /// otherwise a [`crate::Registry`] runs it behind
    /// [`crate::budget::Enforced`], which stops it from outside.
    fn enforces_budget(&self) -> bool {
        false
    }
}

/// Names of the built-in backends, compiled in or not.
pub const BACKENDS: &[&str] = &["sqp", "ipopt", "alm"];

/// The built-in backend called `name` ([`crate::Registry::builtin`]), or an
/// error saying why it is not available.
pub fn backend(name: &str) -> Result<std::sync::Arc<dyn Solver>, SolverError> {
    crate::Registry::builtin().get(name)
}

/// Names of the built-in backends compiled into this build.
pub fn available_backends() -> Vec<&'static str> {
    crate::Registry::builtin().names()
}

/// Largest violation of `g_l <= g <= g_u` and `x_l <= x <= x_u`.
pub fn max_violation(nlp: &dyn Nlp, x: &[f64], g: &[f64]) -> f64 {
    let (gl, gu) = nlp.con_bounds();
    let (xl, xu) = nlp.var_bounds();
    let mut v: f64 = 0.0;
    for i in 0..g.len() {
        v = v.max(gl[i] - g[i]).max(g[i] - gu[i]);
        if g[i].is_nan() {
            return f64::INFINITY;
        }
    }
    for i in 0..x.len() {
        v = v.max(xl[i] - x[i]).max(x[i] - xu[i]);
    }
    v
}
