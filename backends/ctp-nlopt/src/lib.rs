//! # ctp-nlopt — the `slsqp` and `auglag` backends: NLopt
//!
//! [NLopt](https://nlopt.readthedocs.io) (S. G. Johnson, *The NLopt
//! nonlinear-optimization package*), through the crate `nlopt`, which
//! builds NLopt's C sources with cmake and links them statically. Two of
//! its gradient-based algorithms for general constraints:
//!
//! * `slsqp` — `NLOPT_LD_SLSQP`: D. Kraft's sequential least-squares
//!   quadratic programming (D. Kraft, *A software package for sequential
//!   quadratic programming*, DFVLR-FB 88-28, 1988): an SQP method with a
//!   dense BFGS Hessian approximation and dense LSQ subproblems, so its
//!   work per iteration grows like `n^2 (m + n)`;
//! * `auglag` — `NLOPT_AUGLAG` with `NLOPT_LD_LBFGS` as the subsidiary
//!   solver: an augmented Lagrangian (A. R. Conn, N. I. M. Gould,
//!   Ph. L. Toint, SIAM J. Numer. Anal. 28, 1991; E. G. Birgin,
//!   J. M. Martínez, *Practical Augmented Lagrangian Methods*, 2014) whose
//!   bound-constrained subproblems L-BFGS solves (L. Lukšan's code).
//!
//! Neither asks for a Hessian.
//!
//! ## How a ctp [`Nlp`] maps to NLopt
//!
//! * variable bounds are NLopt's bounds (infinite ends allowed); NLopt
//!   refuses a start outside them, so it starts from the start's
//!   projection on the box;
//! * each equality row (`g_l = g_u`) is an equality constraint
//!   `g - g_l = 0`;
//! * each finite end of any other row is one inequality `g - g_u <= 0` or
//!   `g_l - g <= 0` (a two-sided row gives two); rows with no finite end
//!   are left out;
//! * both sets go in as NLopt "mconstraints" with the tolerance
//!   `feasibility_tol` each; NLopt wants their gradients dense (`m x n`),
//!   filled from the sparse Jacobian.
//!
//! NLopt returns no multipliers: `lambda` is the least-squares estimate on
//! the active rows ([`ctp_adapter::measures`]).
//!
//! ## Settings
//!
//! * `max_iterations`: NLopt's `maxeval`, the number of evaluations of the
//!   objective (each with the rows at the same point), line-search trials
//!   included. For `slsqp` an iteration takes one or a few; for `auglag`
//!   every L-BFGS evaluation of every subproblem counts (its outer loop
//!   evaluates a few points more).
//! * `time_limit_s`: NLopt's `maxtime`.
//! * `feasibility_tol`: the constraints' tolerance (NLopt uses it to call a
//!   point feasible in its stopping tests) and ctp's final test.
//! * `optimality_tol`: ctp's final test only. NLopt stops on relative
//!   changes of `f` and `x` (options `ftol_rel`, `xtol_rel`); the status is
//!   then decided by ctp's one test ([`ctp_adapter::verdict`]): `Converged`
//!   only when the final point is feasible and stationary to the
//!   tolerances, else `Stalled` (or `LocallyInfeasible`) with the failing
//!   test named. NLopt's `MAXEVAL_REACHED` is `IterationLimit`,
//!   `MAXTIME_REACHED` is `TimeLimit`.
//! * `warm_start`: not used (NLopt takes no initial multipliers).
//! * `budget`: tested before each evaluation NLopt asks for; once a count
//!   has reached its limit every later request is answered with NaN
//!   without evaluating, NLopt ends, and the status is `EvaluationLimit`
//!   at NLopt's returned point (its best point so far).
//!
//! The evaluation counts (`Outcome.stats`) are NLopt's requests plus one
//! objective and gradient at the returned point (the final test).
//!
//! `iterations` is the number of evaluations with a gradient after the
//! first: for `slsqp` that is its iterations (it asks for the gradient once
//! per accepted point), for `auglag` its L-BFGS evaluations. The history of
//! `slsqp` has one record per iteration (the stationarity residual with the
//! least-squares multipliers of that point); that of `auglag` the start and
//! the end.
//!
//! A panic in an evaluation is caught (it must not cross NLopt's C frames):
//! every later evaluation returns NaN at once, NLopt ends, and the solve
//! returns [`SolverError::Internal`] with the panic's message.

use ctp_adapter::options::Options;
use ctp_adapter::{measures, measures_at, verdict, Claim, Evaluator};
use ctp_solvers::options::{Kind, Spec};
use ctp_solvers::{
    max_violation, IterRecord, Nlp, Outcome, Settings, Solver, SolverError, WarmStart,
};
use nlopt::{Algorithm, FailState, Nlopt, SuccessState, Target};
use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// NLopt's SLSQP (name `slsqp`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Slsqp;

/// NLopt's AUGLAG with L-BFGS (name `auglag`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Auglag;

const NONNEG: Kind = Kind::Real {
    min: 0.0,
    max: f64::MAX,
    open_min: false,
};

/// Options of `slsqp`.
pub const SLSQP_OPTIONS: &[Spec] = &[
    Spec {
        name: "ftol_rel",
        kind: NONNEG,
        default: "1e-12",
        doc: "NLopt stops when an iteration changes f by less than this, relative (0: off)",
    },
    Spec {
        name: "xtol_rel",
        kind: NONNEG,
        default: "1e-12",
        doc: "NLopt stops when an iteration changes x by less than this, relative (0: off)",
    },
];

/// Options of `auglag` (the tolerances apply to the outer loop and to
/// L-BFGS).
pub const AUGLAG_OPTIONS: &[Spec] = &[
    Spec {
        name: "ftol_rel",
        kind: NONNEG,
        default: "1e-12",
        doc: "NLopt stops (outer loop and L-BFGS) when f changes by less than this, relative (0: off)",
    },
    Spec {
        name: "xtol_rel",
        kind: NONNEG,
        default: "1e-12",
        doc: "NLopt stops (outer loop and L-BFGS) when x changes by less than this, relative (0: off)",
    },
    Spec {
        name: "lbfgs_memory",
        kind: Kind::Int { min: 0, max: 1000 },
        default: "0",
        doc: "L-BFGS memory (0: NLopt's heuristic)",
    },
];

/// Which NLopt algorithm.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Alg {
    Slsqp,
    Auglag,
}

impl Alg {
    fn name(self) -> &'static str {
        match self {
            Alg::Slsqp => "slsqp",
            Alg::Auglag => "auglag",
        }
    }
    fn table(self) -> &'static [Spec] {
        match self {
            Alg::Slsqp => SLSQP_OPTIONS,
            Alg::Auglag => AUGLAG_OPTIONS,
        }
    }
}

macro_rules! solver {
    ($t:ty, $alg:expr) => {
        impl Solver for $t {
            fn name(&self) -> &'static str {
                $alg.name()
            }
            fn enforces_budget(&self) -> bool {
                true
            }
            fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
                settings.validate()?;
                Options::parse($alg.name(), $alg.table(), &settings.options).map(|_| ())
            }
            fn solve(
                &self,
                nlp: &dyn Nlp,
                settings: &Settings,
                _warm: Option<&WarmStart>,
            ) -> Result<Outcome, SolverError> {
                solve($alg, nlp, settings)
            }
        }
    };
}
solver!(Slsqp, Alg::Slsqp);
solver!(Auglag, Alg::Auglag);

/// The rows in NLopt's form.
struct Rows {
    /// `(row, bound, sign)`: the inequality `sign (g_row - bound) <= 0`.
    ineq: Vec<(usize, f64, f64)>,
    /// `(row, value)`: the equality `g_row - value = 0`.
    eq: Vec<(usize, f64)>,
    /// For each row, its inequalities (index into `ineq`) or equality
    /// (index into `eq`).
    of_row: Vec<Vec<usize>>,
    eq_of_row: Vec<Option<usize>>,
}

impl Rows {
    fn new(nlp: &dyn Nlp) -> Self {
        let (gl, gu) = nlp.con_bounds();
        let m = nlp.num_cons();
        let mut r = Rows {
            ineq: Vec::new(),
            eq: Vec::new(),
            of_row: vec![Vec::new(); m],
            eq_of_row: vec![None; m],
        };
        for i in 0..m {
            if gl[i] == gu[i] {
                r.eq_of_row[i] = Some(r.eq.len());
                r.eq.push((i, gl[i]));
                continue;
            }
            if gu[i].is_finite() {
                r.of_row[i].push(r.ineq.len());
                r.ineq.push((i, gu[i], 1.0));
            }
            if gl[i].is_finite() {
                r.of_row[i].push(r.ineq.len());
                r.ineq.push((i, gl[i], -1.0));
            }
        }
        r
    }
}

/// State shared by NLopt's callbacks.
struct Shared<'a> {
    ev: Evaluator<'a>,
    rows: Rows,
    settings: &'a Settings,
    alg: Alg,
    start: Instant,
    g: RefCell<Vec<f64>>,
    jac: RefCell<Vec<f64>>,
    /// Evaluations with a gradient.
    grad_evals: Cell<usize>,
    history: RefCell<Vec<IterRecord>>,
    /// The point of the last history record.
    last_x: RefCell<Vec<f64>>,
    /// The first panic's message; once set every callback returns NaN.
    panic: RefCell<Option<String>>,
    /// The kind of the evaluation budget used up; once set every callback
    /// returns NaN without evaluating (NLopt then ends).
    over_budget: Cell<Option<&'static str>>,
}

impl Shared<'_> {
    /// Run `f` unless an earlier callback panicked; a panic is kept.
    fn guard(&self, f: impl FnOnce() -> f64) -> f64 {
        if self.panic.borrow().is_some() || self.over_budget.get().is_some() {
            return f64::NAN;
        }
        if let Some(kind) = self.ev.budget_reached() {
            self.over_budget.set(Some(kind));
            return f64::NAN;
        }
        match catch_unwind(AssertUnwindSafe(f)) {
            Ok(v) => v,
            Err(p) => {
                *self.panic.borrow_mut() = Some(ctp_adapter::panic_text(&*p));
                f64::NAN
            }
        }
    }

    fn objective(&self, x: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let mut grad = grad;
        let f = self.guard(|| {
            let f = self.ev.objective(x);
            if let Some(g) = grad.as_deref_mut() {
                self.ev.gradient(x, g);
                let k = self.grad_evals.get();
                self.grad_evals.set(k + 1);
                if self.alg == Alg::Slsqp || k == 0 {
                    self.record(k, x, f, g);
                }
            }
            f
        });
        if f.is_nan() {
            if let Some(g) = grad {
                g.iter_mut().for_each(|v| *v = f64::NAN);
            }
        }
        f
    }

    /// One history record at `x` (the least-squares multipliers' residual).
    fn record(&self, iter: usize, x: &[f64], f: f64, grad: &[f64]) {
        let m = measures_at(&self.ev, x, f, grad.to_vec(), None, self.settings);
        let mut last = self.last_x.borrow_mut();
        let step = if last.is_empty() {
            0.0
        } else {
            ctp_adapter::inf_norm(
                &x.iter()
                    .zip(last.iter())
                    .map(|(a, b)| a - b)
                    .collect::<Vec<_>>(),
            )
        };
        last.clear();
        last.extend_from_slice(x);
        self.history.borrow_mut().push(IterRecord {
            iter,
            objective: f,
            primal_infeasibility: m.max_violation,
            dual_infeasibility: m.kkt_residual,
            step_length: step,
            penalty: 0.0,
            elapsed_s: self.start.elapsed().as_secs_f64(),
        });
    }

    /// The rows (and the dense Jacobian of the selected ones) at `x`:
    /// `value(k, g)` gives output `k`, `rows_of(r)` the outputs of row `r`
    /// with their signs.
    fn mconstraint(
        &self,
        out: &mut [f64],
        x: &[f64],
        grad: Option<&mut [f64]>,
        value: impl Fn(usize, &[f64]) -> f64,
        rows_of: impl Fn(usize, &mut Vec<(usize, f64)>),
    ) {
        let mut grad = grad;
        let ok = self.guard(|| {
            let mut g = self.g.borrow_mut();
            self.ev.constraints(x, &mut g);
            for (k, o) in out.iter_mut().enumerate() {
                *o = value(k, &g);
            }
            if let Some(d) = grad.as_deref_mut() {
                let mut jac = self.jac.borrow_mut();
                self.ev.jacobian(x, &mut jac);
                d.iter_mut().for_each(|v| *v = 0.0);
                let n = x.len();
                let s = self.ev.nlp.jacobian_structure();
                let mut outs = Vec::with_capacity(2);
                for (k, &v) in jac.iter().enumerate() {
                    outs.clear();
                    rows_of(s.rows[k], &mut outs);
                    for &(o, sign) in &outs {
                        d[o * n + s.cols[k]] += sign * v;
                    }
                }
            }
            0.0
        });
        if ok.is_nan() {
            out.iter_mut().for_each(|v| *v = f64::NAN);
            if let Some(d) = grad {
                d.iter_mut().for_each(|v| *v = f64::NAN);
            }
        }
    }

    fn ineq(&self, out: &mut [f64], x: &[f64], grad: Option<&mut [f64]>) {
        let rows = &self.rows;
        self.mconstraint(
            out,
            x,
            grad,
            |k, g| {
                let (r, b, s) = rows.ineq[k];
                s * (g[r] - b)
            },
            |r, v| v.extend(rows.of_row[r].iter().map(|&k| (k, rows.ineq[k].2))),
        );
    }

    fn eq(&self, out: &mut [f64], x: &[f64], grad: Option<&mut [f64]>) {
        let rows = &self.rows;
        self.mconstraint(
            out,
            x,
            grad,
            |k, g| {
                let (r, b) = rows.eq[k];
                g[r] - b
            },
            |r, v| v.extend(rows.eq_of_row[r].map(|k| (k, 1.0))),
        );
    }
}

fn internal(alg: Alg, what: &str, e: FailState) -> SolverError {
    SolverError::Internal {
        backend: alg.name(),
        reason: format!("NLopt refused {what}: {e:?}"),
    }
}

fn solve(alg: Alg, nlp: &dyn Nlp, settings: &Settings) -> Result<Outcome, SolverError> {
    settings.validate()?;
    let opts = Options::parse(alg.name(), alg.table(), &settings.options)?;
    ctp_adapter::validate_problem(nlp)?;
    let start = Instant::now();
    let sh = Shared {
        ev: Evaluator::with_budget(nlp, &settings.budget),
        rows: Rows::new(nlp),
        settings,
        alg,
        start,
        g: RefCell::new(vec![0.0; nlp.num_cons()]),
        jac: RefCell::new(vec![0.0; nlp.jacobian_structure().nnz()]),
        grad_evals: Cell::new(0),
        history: RefCell::new(Vec::new()),
        last_x: RefCell::new(Vec::new()),
        panic: RefCell::new(None),
        over_budget: Cell::new(None),
    };
    let n = nlp.num_vars();
    // NLopt refuses a start outside the bounds: it starts from its projection
    let (xl, xu) = nlp.var_bounds();
    let mut x: Vec<f64> = (0..n)
        .map(|i| nlp.initial_point()[i].clamp(xl[i], xu[i]))
        .collect();
    let t0 = std::time::Instant::now();
    let result = {
        let algorithm = match alg {
            Alg::Slsqp => Algorithm::Slsqp,
            Alg::Auglag => Algorithm::Auglag,
        };
        let mut opt = Nlopt::new(
            algorithm,
            n,
            |x: &[f64], g: Option<&mut [f64]>, _: &mut ()| sh.objective(x, g),
            Target::Minimize,
            (),
        );
        configure(&mut opt, alg, &sh, &opts)?;
        opt.optimize(&mut x)
    };
    if let Some(p) = sh.panic.take() {
        return Err(SolverError::Internal {
            backend: alg.name(),
            reason: format!("panic in an evaluation: {p}"),
        });
    }
    let (claim, said) = match result {
        Ok((SuccessState::MaxEvalReached, _)) => (Claim::IterationLimit, "MAXEVAL_REACHED"),
        Ok((SuccessState::MaxTimeReached, _)) => (Claim::TimeLimit, "MAXTIME_REACHED"),
        Ok((s, _)) => (Claim::Stopped(format!("NLopt: {s:?}")), ""),
        Err((FailState::RoundoffLimited, _)) => {
            (Claim::Stopped("NLopt: roundoff limited".into()), "")
        }
        Err((FailState::Failure, _)) => (Claim::Stopped("NLopt: failure".into()), ""),
        Err((e, _)) => return Err(internal(alg, "the problem", e)),
    };
    // a stop of NLopt's own once the time limit has passed (its time test
    // comes after its other tests) is a stop at the time limit; any stop
    // after the budget was used up is a stop at the budget
    let claim = match (claim, sh.over_budget.get()) {
        (_, Some(kind)) => Claim::EvaluationLimit(sh.ev.budget_message(kind)),
        (Claim::Stopped(_), None) if t0.elapsed().as_secs_f64() >= settings.time_limit_s => {
            Claim::TimeLimit
        }
        (c, None) => c,
    };
    finish(alg, &sh, settings, x, claim, said)
}

fn configure<F: nlopt::ObjFn<()>>(
    opt: &mut Nlopt<F, ()>,
    alg: Alg,
    sh: &Shared<'_>,
    opts: &Options,
) -> Result<(), SolverError> {
    let nlp = sh.ev.nlp;
    let settings = sh.settings;
    let (xl, xu) = nlp.var_bounds();
    let e = |what: &'static str| move |f| internal(alg, what, f);
    opt.set_lower_bounds(xl).map_err(e("the lower bounds"))?;
    opt.set_upper_bounds(xu).map_err(e("the upper bounds"))?;
    let tol = settings.feasibility_tol;
    if !sh.rows.ineq.is_empty() {
        let k = sh.rows.ineq.len();
        opt.add_inequality_mconstraint(
            k,
            |out: &mut [f64], x: &[f64], g: Option<&mut [f64]>, _: &mut ()| sh.ineq(out, x, g),
            (),
            &vec![tol; k],
        )
        .map_err(e("the inequality rows"))?;
    }
    if !sh.rows.eq.is_empty() {
        let k = sh.rows.eq.len();
        opt.add_equality_mconstraint(
            k,
            |out: &mut [f64], x: &[f64], g: Option<&mut [f64]>, _: &mut ()| sh.eq(out, x, g),
            (),
            &vec![tol; k],
        )
        .map_err(e("the equality rows"))?;
    }
    let (ftol, xtol) = (opts.f64("ftol_rel"), opts.f64("xtol_rel"));
    opt.set_ftol_rel(ftol).map_err(e("ftol_rel"))?;
    opt.set_xtol_rel(xtol).map_err(e("xtol_rel"))?;
    let maxeval = settings.max_iterations.min(i32::MAX as usize) as u32;
    opt.set_maxeval(maxeval).map_err(e("maxeval"))?;
    if settings.time_limit_s.is_finite() {
        opt.set_maxtime(settings.time_limit_s)
            .map_err(e("maxtime"))?;
    }
    if alg == Alg::Auglag {
        let mut local = opt.get_local_optimizer(Algorithm::Lbfgs);
        local.set_ftol_rel(ftol).map_err(e("L-BFGS's ftol_rel"))?;
        local.set_xtol_rel(xtol).map_err(e("L-BFGS's xtol_rel"))?;
        let mem = opts.usize("lbfgs_memory");
        if mem > 0 {
            local
                .set_vector_storage(Some(mem))
                .map_err(e("lbfgs_memory"))?;
        }
        opt.set_local_optimizer(local)
            .map_err(e("L-BFGS as the local optimizer"))?;
    }
    Ok(())
}

fn finish(
    alg: Alg,
    sh: &Shared<'_>,
    settings: &Settings,
    x: Vec<f64>,
    claim: Claim,
    said: &str,
) -> Result<Outcome, SolverError> {
    let nlp = sh.ev.nlp;
    let m = measures(&sh.ev, &x, None, settings);
    let (status, why) = verdict(&claim, &m, settings);
    let evals = sh.grad_evals.get();
    let iterations = evals.saturating_sub(1);
    let mut history = sh.history.take();
    if alg == Alg::Auglag || history.last().map(|r| r.iter) != Some(iterations) {
        let mut g = vec![0.0; nlp.num_cons()];
        sh.ev.constraints(&x, &mut g);
        history.push(IterRecord {
            iter: iterations,
            objective: m.objective,
            primal_infeasibility: max_violation(nlp, &x, &g),
            dual_infeasibility: m.kkt_residual,
            step_length: 0.0,
            penalty: 0.0,
            elapsed_s: sh.start.elapsed().as_secs_f64(),
        });
    }
    let summary = format!(
        "NLopt {}{}{}: {} evaluations with gradient, {} inequality and {} equality constraints",
        alg.name(),
        if said.is_empty() { "" } else { " " },
        said,
        evals,
        sh.rows.ineq.len(),
        sh.rows.eq.len()
    );
    let message = if why.is_empty() {
        summary
    } else {
        format!("{why}; {summary}")
    };
    let mut counters = BTreeMap::new();
    counters.insert("gradient_evaluations".to_string(), evals as u64);
    counters.insert("inequalities".to_string(), sh.rows.ineq.len() as u64);
    counters.insert("equalities".to_string(), sh.rows.eq.len() as u64);
    let total = sh.start.elapsed().as_secs_f64();
    Ok(Outcome {
        solver: alg.name().into(),
        status,
        x,
        lambda: m.lambda,
        z: m.z,
        objective: m.objective,
        max_violation: m.max_violation,
        kkt_residual: m.kkt_residual,
        iterations,
        history,
        stats: sh.ev.stats(total),
        message,
        counters,
    })
}
