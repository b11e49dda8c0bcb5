//! The backend contract: what every [`Solver`] registered with ctp must do,
//! checked by one function, [`contract`], that the built-in backends' tests
//! and an external adapter's tests call alike.
//!
//! | check | what |
//! |---|---|
//! | each problem of [`super::problems`] | the outcome [`super::check`] accepts, and its shape: `x`, `z` of n entries, `lambda` of m, the backend's name, evaluations counted, a history that starts at iteration 0 |
//! | `determinism` | two solves of `hs071`, `hs013` and `infeasible_disk_halfplane` give the same status, iterations and bits of `x` and `lambda` |
//! | `iteration_limit` | `hs071` with `max_iterations = 1`: status `IterationLimit`, at most 1 iteration |
//! | `time_limit` | `rosenbrock_ext10` with a time limit of 1 ns: status `TimeLimit` |
//! | `nan_start` | a start where the objective is NaN: status `EvaluationError`, no panic |
//! | `invalid_settings` | `max_iterations = 0` and an unknown backend option: `check_settings` and `solve` return an error, no panic |
//! | `evaluation_limit` | `hs071` with a budget of half the evaluations of each kind an unlimited solve makes (of the kinds it makes at least 4 of): status `EvaluationLimit`, at most [`BUDGET_OVERSHOOT`] evaluations of that kind past the limit, a finite point whose objective is the reported one |
//!
//! A backend that cannot pass a check **by its algorithm** says so with an
//! [`Exemption`] naming the problem or check and the reason (for example a
//! first-order method that does not reach 1e-6 on `rosenbrock_ext10` within
//! the budget, or one that solves only problems with bounds and no
//! degenerate rows): the check is then still run and reported, but does not
//! fail the contract. An exemption that names no problem or check is itself
//! a failure (so a typo cannot hide one).

use super::{check, problem, problems};
use crate::api::{EvalBudget, Outcome, Settings, Solver, Status};
use ctp_autodiff::{Nlp, Out, ProblemBuilder, Scalar, Term, VarSpec};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The checks of the contract besides the problems of the suite.
pub const CHECKS: &[&str] = &[
    "determinism",
    "iteration_limit",
    "time_limit",
    "nan_start",
    "invalid_settings",
    "evaluation_limit",
];

/// How many evaluations of a kind a backend may make past its limit in
/// [`Settings::budget`]: the rest of one iteration (a line search's
/// trials) and the final measures at the returned point.
pub const BUDGET_OVERSHOOT: usize = 10;

/// A problem or check a backend cannot pass by its algorithm, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Exemption {
    /// A problem name of [`problems`] or a check of [`CHECKS`].
    pub item: &'static str,
    /// Why the backend cannot, by its algorithm.
    pub reason: &'static str,
}

/// What [`contract`] found.
#[derive(Clone, Debug, Default)]
pub struct ContractReport {
    /// Backend.
    pub backend: String,
    /// Problems and checks passed.
    pub passed: Vec<String>,
    /// Problems and checks failed, with what went wrong.
    pub failures: Vec<String>,
    /// Exempted problems and checks that did not pass: (item, reason, what
    /// went wrong).
    pub exempted: Vec<(String, String, String)>,
    /// Exempted problems and checks that passed all the same.
    pub exempt_but_passed: Vec<String>,
}

impl ContractReport {
    /// `true` when nothing failed.
    pub fn ok(&self) -> bool {
        self.failures.is_empty()
    }
    /// Panic with every failure when the contract does not hold (for tests).
    pub fn assert_ok(&self) {
        assert!(
            self.ok(),
            "backend `{}` breaks the contract:\n{}",
            self.backend,
            self.failures.join("\n")
        );
    }
}

/// `-ln(x) + (x - 2)^2`, NaN for `x < 0`.
struct LogTerm;
impl Term<1> for LogTerm {
    fn outputs(&self) -> usize {
        1
    }
    fn eval<S: Scalar>(&self, x: &[S; 1], out: &mut Out<'_, S>) {
        out.set(0, (x[0] - 2.0).powi(2) + x[0].ln());
    }
}

fn shape(solver: &dyn Solver, nlp: &dyn Nlp, out: &Outcome) -> Result<(), String> {
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    if out.x.len() != n || out.z.len() != n || out.lambda.len() != m {
        return Err(format!(
            "sizes: x {}, z {}, lambda {} for n = {n}, m = {m}",
            out.x.len(),
            out.z.len(),
            out.lambda.len()
        ));
    }
    if out.solver != solver.name() {
        return Err(format!(
            "outcome names solver `{}`, the backend is `{}`",
            out.solver,
            solver.name()
        ));
    }
    if out.stats.objective == 0 && out.stats.gradient == 0 {
        return Err("no evaluation counted in `stats`".into());
    }
    if out.history.first().is_some_and(|r| r.iter != 0) {
        return Err("the history does not start at iteration 0".into());
    }
    Ok(())
}

/// Run `f`, turning a panic into an error.
fn guarded(f: impl FnOnce() -> Result<(), String>) -> Result<(), String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => Err(format!(
            "panicked: {}",
            p.downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default()
        )),
    }
}

fn solve_problem(solver: &dyn Solver, name: &str, s: &Settings) -> Result<Outcome, String> {
    let p = problem(name).ok_or_else(|| format!("no suite problem `{name}`"))?;
    solver
        .solve(&p.problem, s, None)
        .map_err(|e| format!("{name}: solve returned an error: {e}"))
}

fn determinism(solver: &dyn Solver, s: &Settings) -> Result<(), String> {
    for name in ["hs071", "hs013", "infeasible_disk_halfplane"] {
        let a = solve_problem(solver, name, s)?;
        let b = solve_problem(solver, name, s)?;
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        if a.status != b.status
            || a.iterations != b.iterations
            || bits(&a.x) != bits(&b.x)
            || bits(&a.lambda) != bits(&b.lambda)
        {
            return Err(format!(
                "{name}: two solves differ ({} / {} iterations {} / {})",
                a.status, b.status, a.iterations, b.iterations
            ));
        }
    }
    Ok(())
}

fn iteration_limit(solver: &dyn Solver, s: &Settings) -> Result<(), String> {
    let out = solve_problem(solver, "hs071", &s.clone().with_max_iterations(1))?;
    if out.status != Status::IterationLimit || out.iterations > 1 {
        return Err(format!(
            "hs071 with max_iterations = 1: status {} after {} iterations, expected iteration limit",
            out.status, out.iterations
        ));
    }
    Ok(())
}

fn time_limit(solver: &dyn Solver, s: &Settings) -> Result<(), String> {
    let out = solve_problem(solver, "rosenbrock_ext10", &s.clone().with_time_limit(1e-9))?;
    if out.status != Status::TimeLimit {
        return Err(format!(
            "rosenbrock_ext10 with a 1 ns time limit: status {}, expected time limit",
            out.status
        ));
    }
    Ok(())
}

fn nan_start(solver: &dyn Solver, s: &Settings) -> Result<(), String> {
    let mut b = ProblemBuilder::new();
    b.add_var(VarSpec {
        name: "x".into(),
        lo: -5.0,
        hi: -1.0,
        start: -2.0,
    });
    b.add_objective("f", LogTerm, [0]);
    let p = b.build().map_err(|e| e.to_string())?;
    let out = solver
        .solve(&p, s, None)
        .map_err(|e| format!("solve returned an error: {e}"))?;
    if out.status != Status::EvaluationError {
        return Err(format!(
            "objective NaN at the start: status {}, expected evaluation error",
            out.status
        ));
    }
    Ok(())
}

fn invalid_settings(solver: &dyn Solver, s: &Settings) -> Result<(), String> {
    let p = problem("hs035").expect("suite problem");
    let zero = s.clone().with_max_iterations(0);
    let bad = s.clone().with_option("no_such_option_of_any_backend", "1");
    for (what, st) in [("max_iterations = 0", &zero), ("an unknown option", &bad)] {
        if solver.check_settings(st).is_ok() {
            return Err(format!("check_settings accepts {what}"));
        }
        if solver.solve(&p.problem, st, None).is_ok() {
            return Err(format!("solve accepts {what}"));
        }
    }
    Ok(())
}

fn evaluation_limit(solver: &dyn Solver, s: &Settings) -> Result<(), String> {
    let p = problem("hs071").expect("suite problem");
    let free = solve_problem(solver, "hs071", s)?;
    let counts = free.stats.counts();
    let mut tried = 0;
    for (k, kind) in EvalBudget::KINDS.iter().enumerate() {
        if counts[k] < 4 {
            continue;
        }
        tried += 1;
        let limit = counts[k] / 2;
        let mut budget = EvalBudget::default();
        match k {
            0 => budget.objective = Some(limit),
            1 => budget.gradient = Some(limit),
            2 => budget.constraints = Some(limit),
            3 => budget.jacobian = Some(limit),
            _ => budget.hessian = Some(limit),
        }
        let out = solver
            .solve(&p.problem, &s.clone().with_budget(budget), None)
            .map_err(|e| format!("{kind} budget {limit}: solve returned an error: {e}"))?;
        let used = out.stats.counts()[k];
        if out.status != Status::EvaluationLimit || used > limit + BUDGET_OVERSHOOT {
            return Err(format!(
                "hs071 with a {kind} budget of {limit} (unlimited: {}): status {} after {used} {kind} evaluations, expected evaluation limit within {BUDGET_OVERSHOOT} past it",
                counts[k], out.status
            ));
        }
        let f = p.problem.objective(&out.x);
        if out.x.len() != p.problem.num_vars() || !f.is_finite() || f != out.objective {
            return Err(format!(
                "hs071 stopped at the {kind} budget: the reported objective {} is not f(x) = {f}",
                out.objective
            ));
        }
    }
    if tried == 0 {
        return Err(format!(
            "an unlimited hs071 solve made fewer than 4 evaluations of every kind: {counts:?}"
        ));
    }
    Ok(())
}

/// Check `solver` against the contract with the default [`Settings`].
pub fn contract(solver: &dyn Solver, exemptions: &[Exemption]) -> ContractReport {
    contract_with(solver, &Settings::default(), exemptions)
}

/// Check `solver` against the contract with `settings` as the base of every
/// solve (an adapter whose method needs more iterations passes them here;
/// the limit checks set their own limit on top).
pub fn contract_with(
    solver: &dyn Solver,
    settings: &Settings,
    exemptions: &[Exemption],
) -> ContractReport {
    let mut rep = ContractReport {
        backend: solver.name().to_string(),
        ..Default::default()
    };
    let names: Vec<&str> = problems().iter().map(|p| p.name).collect();
    for e in exemptions {
        if !names.contains(&e.item) && !CHECKS.contains(&e.item) {
            rep.failures.push(format!(
                "exemption of `{}`: no such problem or check (problems: {}; checks: {})",
                e.item,
                names.join(", "),
                CHECKS.join(", ")
            ));
        }
    }
    let mut record = |item: &str, r: Result<(), String>| {
        let ex = exemptions.iter().find(|e| e.item == item);
        match (r, ex) {
            (Ok(()), None) => rep.passed.push(item.to_string()),
            (Ok(()), Some(_)) => rep.exempt_but_passed.push(item.to_string()),
            (Err(e), None) => rep.failures.push(format!("{item}: {e}")),
            (Err(e), Some(x)) => rep
                .exempted
                .push((item.to_string(), x.reason.to_string(), e)),
        }
    };
    for p in problems() {
        let r = guarded(|| {
            let out = solver
                .solve(&p.problem, settings, None)
                .map_err(|e| format!("solve returned an error: {e}"))?;
            shape(solver, &p.problem, &out)?;
            check(&out, &p.expected)
        });
        record(p.name, r);
    }
    for (name, f) in CHECK_FNS {
        record(name, guarded(|| f(solver, settings)));
    }
    rep
}

type Check = fn(&dyn Solver, &Settings) -> Result<(), String>;
const CHECK_FNS: [(&str, Check); 6] = [
    ("determinism", determinism),
    ("iteration_limit", iteration_limit),
    ("time_limit", time_limit),
    ("nan_start", nan_start),
    ("invalid_settings", invalid_settings),
    ("evaluation_limit", evaluation_limit),
];

/// One check of [`CHECKS`] alone (for an adapter's own test of it).
pub fn run_check(solver: &dyn Solver, check: &str, settings: &Settings) -> Result<(), String> {
    let (_, f) = CHECK_FNS
        .iter()
        .find(|(n, _)| *n == check)
        .ok_or_else(|| format!("no check `{check}` (checks: {})", CHECKS.join(", ")))?;
    guarded(|| f(solver, settings))
}
