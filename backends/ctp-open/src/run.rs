//! One run of OpEn on the [`Setup`] (its PANOC alone for a bound-constrained
//! problem, else its augmented Lagrangian / penalty method), and the
//! restarts from its solution with a tighter tolerance ([`run`]).

use super::{Setup, Trace, NAME};
use ctp_adapter::options::Options;
use ctp_adapter::{measures, Claim};
use ctp_solvers::{Settings, SolverError};
use optimization_engine::alm::{
    AlmCache, AlmFactory, AlmOptimizer, AlmOptimizerStatus, AlmProblem,
};
use optimization_engine::constraints::Rectangle;
use optimization_engine::core::panoc::{PANOCCache, PANOCOptimizer};
use optimization_engine::core::{ExitStatus, Problem};
use optimization_engine::{FunctionCallResult, SolverError as OpenError};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// Where and how one run of OpEn starts.
struct Start {
    x0: Vec<f64>,
    /// Initial multipliers on the F1 rows.
    y0: Option<Vec<f64>>,
    c0: f64,
    /// OpEn's (gamma-scaled) tolerance.
    eps: f64,
    max_outer: usize,
    time: Option<Duration>,
}

/// What a run of OpEn returned.
pub(crate) struct Run {
    pub(crate) claim: Claim,
    pub(crate) x: Vec<f64>,
    pub(crate) y: Option<Vec<f64>>,
    pub(crate) penalty: f64,
    pub(crate) outer: usize,
    pub(crate) inner: usize,
    pub(crate) summary: String,
}

fn duration(secs: f64) -> Option<Duration> {
    Duration::try_from_secs_f64(secs).ok()
}

/// Smallest gamma-scaled tolerance a restart asks of OpEn.
const MIN_EPS: f64 = 1e-15;

/// Run OpEn, and again from its solution with a tighter (gamma-scaled)
/// tolerance while it converged in its own measure but not in ctp's
/// (`restarts` times at most, within the iteration and time budget).
pub(crate) fn run(
    setup: &Setup<'_>,
    trace: &Trace,
    settings: &Settings,
    opts: &Options,
    y0: Option<&[f64]>,
    start: Instant,
) -> Result<(Run, usize), SolverError> {
    let mut at = Start {
        x0: setup.ev.nlp.initial_point().to_vec(),
        y0: y0.map(|y| setup.f1.global.iter().map(|&i| y[i]).collect()),
        c0: opts.f64("initial_penalty"),
        eps: settings.optimality_tol,
        max_outer: settings.max_iterations,
        time: duration(settings.time_limit_s),
    };
    let mut restarts = 0;
    let mut outer = 0;
    let mut inner = 0;
    loop {
        let attempt = catch_unwind(AssertUnwindSafe(|| {
            if setup.f1.is_empty() && setup.f2.is_empty() {
                run_panoc(setup, trace, opts, &at)
            } else {
                run_alm(setup, trace, settings, opts, &at)
            }
        }));
        let mut r = match attempt {
            Ok(r) => r?,
            // OpEn asserts on its status when its time runs out before the
            // first subproblem: that is a stop at the time limit
            Err(_) if start.elapsed().as_secs_f64() >= settings.time_limit_s => Run {
                claim: Claim::TimeLimit,
                x: trace.last_u.borrow().clone(),
                y: None,
                penalty: 0.0,
                outer: 0,
                inner: 0,
                summary: "OpEn: out of time before its first subproblem".into(),
            },
            Err(p) => std::panic::resume_unwind(p),
        };
        outer += r.outer;
        inner += r.inner;
        r.outer = outer;
        r.inner = inner;
        if r.claim != Claim::Converged || restarts >= opts.usize("restarts") {
            return Ok((r, restarts));
        }
        let lambda = setup.lambda(&r.x, r.y.as_deref(), r.penalty);
        let m = measures(&setup.ev, &r.x, Some(&lambda), settings);
        let target = settings.optimality_tol * m.s_d;
        let eps = at.eps * 0.5 * target / m.kkt_residual;
        let left = settings.max_iterations.saturating_sub(outer);
        let time = duration(settings.time_limit_s - start.elapsed().as_secs_f64());
        if m.kkt_residual <= target
            || m.max_violation > settings.feasibility_tol
            || !eps.is_finite()
            || eps < MIN_EPS
            || left == 0
            || time.is_none()
        {
            return Ok((r, restarts));
        }
        restarts += 1;
        at = Start {
            x0: r.x,
            y0: r.y,
            c0: r.penalty.max(opts.f64("initial_penalty")),
            eps,
            max_outer: left,
            time,
        };
    }
}

fn claim_of(e: ExitStatus) -> Claim {
    match e {
        ExitStatus::Converged => Claim::Converged,
        ExitStatus::NotConvergedIterations => Claim::IterationLimit,
        ExitStatus::NotConvergedOutOfTime => Claim::TimeLimit,
    }
}

/// An OpEn error: the budget used up is a stop at the budget and
/// non-finite values an evaluation error of the run (both at the last outer
/// iterate), anything else an internal error.
fn failed(setup: &Setup<'_>, trace: &Trace, e: OpenError) -> Result<Run, SolverError> {
    if let Some(kind) = setup.ev.budget_reached() {
        return Ok(Run {
            claim: Claim::EvaluationLimit(setup.ev.budget_message(kind)),
            x: trace.last_u.borrow().clone(),
            y: None,
            penalty: 0.0,
            outer: trace.records.borrow().len() - 1,
            inner: 0,
            summary: "OpEn stopped at the evaluation budget; the point is the last outer iterate"
                .into(),
        });
    }
    match e {
        OpenError::NotFiniteComputation(why) => Ok(Run {
            claim: Claim::EvaluationError(format!("OpEn: non-finite computation: {why}")),
            x: trace.last_u.borrow().clone(),
            y: None,
            penalty: 0.0,
            outer: trace.records.borrow().len() - 1,
            inner: 0,
            summary: String::new(),
        }),
        other => Err(SolverError::Internal {
            backend: NAME,
            reason: format!("OpEn: {other}"),
        }),
    }
}

/// Bound-constrained problem: OpEn's PANOC alone.
fn run_panoc(
    setup: &Setup<'_>,
    trace: &Trace,
    opts: &Options,
    at: &Start,
) -> Result<Run, SolverError> {
    let nlp = setup.ev.nlp;
    let (xl, xu) = nlp.var_bounds();
    let set_u = Rectangle::new(Some(xl), Some(xu));
    let mut u = at.x0.clone();
    let mut cache = PANOCCache::new(nlp.num_vars(), at.eps, opts.usize("lbfgs_memory"));
    let problem = Problem::new(
        &set_u,
        |u: &[f64], g: &mut [f64]| {
            setup.grad(u, g)?;
            trace.barrier_grad(g);
            Ok(())
        },
        |u: &[f64], f: &mut f64| {
            setup.cost(u, f)?;
            trace.barrier_cost(f);
            Ok(())
        },
    );
    let mut solver = PANOCOptimizer::new(problem, &mut cache).with_max_iter(at.max_outer);
    if let Some(d) = at.time {
        solver = solver.with_max_duration(d);
    }
    match solver.solve(&mut u) {
        Ok(st) => {
            trace.outer(setup, &u);
            let mut recs = trace.records.borrow_mut();
            let before = recs.iter().rev().nth(1).map_or(0, |r| r.iter);
            if let Some(r) = recs.last_mut() {
                r.iter = before + st.iterations();
            }
            Ok(Run {
                claim: claim_of(st.exit_status()),
                x: u,
                y: None,
                penalty: 0.0,
                outer: st.iterations(),
                inner: st.iterations(),
                summary: format!(
                    "OpEn PANOC: {:?} after {} iterations, fixed-point residual {:.2e}",
                    st.exit_status(),
                    st.iterations(),
                    st.norm_fpr()
                ),
            })
        }
        Err(e) => failed(setup, trace, e),
    }
}

/// Rows present: OpEn's augmented Lagrangian / penalty method.
fn run_alm(
    setup: &Setup<'_>,
    trace: &Trace,
    settings: &Settings,
    opts: &Options,
    at: &Start,
) -> Result<Run, SolverError> {
    let nlp = setup.ev.nlp;
    let (n, n1, n2) = (nlp.num_vars(), setup.f1.len(), setup.f2.len());
    let (xl, xu) = nlp.var_bounds();
    let set_u = Rectangle::new(Some(xl), Some(xu));
    let ymax = opts.f64("max_multiplier");
    let (y_lo, y_hi) = (vec![-ymax; n1], vec![ymax; n1]);
    let set_c = (n1 > 0).then(|| Rectangle::new(Some(&setup.c_lo[..]), Some(&setup.c_hi[..])));
    let set_y = (n1 > 0).then(|| Rectangle::new(Some(&y_lo[..]), Some(&y_hi[..])));
    let f1 = |u: &[f64], out: &mut [f64]| setup.f1(u, out);
    let f2 = |u: &[f64], out: &mut [f64]| setup.f2(u, out);
    let jf1t = |u: &[f64], d: &[f64], out: &mut [f64]| -> FunctionCallResult {
        setup.budget()?;
        setup.ev.jacobian_t_times_rows(u, d, Some(&setup.f1), out);
        Ok(())
    };
    let jf2t = |u: &[f64], d: &[f64], out: &mut [f64]| -> FunctionCallResult {
        setup.budget()?;
        setup.ev.jacobian_t_times_rows(u, d, Some(&setup.f2), out);
        Ok(())
    };
    let factory = AlmFactory::new(
        |u: &[f64], f: &mut f64| setup.cost(u, f),
        |u: &[f64], g: &mut [f64]| setup.grad(u, g),
        (n1 > 0).then_some(f1),
        (n1 > 0).then_some(jf1t),
        (n2 > 0).then_some(f2),
        (n2 > 0).then_some(jf2t),
        set_c,
        n2,
    );
    let psi = |u: &[f64], xi: &[f64], cost: &mut f64| -> FunctionCallResult {
        {
            let mut last = trace.xi.borrow_mut();
            last.clear();
            last.extend_from_slice(xi);
        }
        factory.psi(u, xi, cost)?;
        trace.barrier_cost(cost);
        Ok(())
    };
    let d_psi = |u: &[f64], xi: &[f64], grad: &mut [f64]| -> FunctionCallResult {
        factory.d_psi(u, xi, grad)?;
        trace.barrier_grad(grad);
        Ok(())
    };
    // OpEn calls the problem's F1 (or, without F1 rows, F2) once per outer
    // iteration, at PANOC's solution: the history is recorded there.
    let f1_outer = move |u: &[f64], out: &mut [f64]| -> FunctionCallResult {
        setup.f1(u, out)?;
        trace.outer(setup, u);
        Ok(())
    };
    let f2_outer = move |u: &[f64], out: &mut [f64]| -> FunctionCallResult {
        setup.f2(u, out)?;
        if n1 == 0 {
            trace.outer(setup, u);
        }
        Ok(())
    };
    let problem = AlmProblem::new(
        set_u,
        set_c,
        set_y,
        psi,
        d_psi,
        (n1 > 0).then_some(f1_outer),
        (n2 > 0).then_some(f2_outer),
        n1,
        n2,
    );
    let eps = at.eps;
    let panoc_cache = PANOCCache::new(n, eps, opts.usize("lbfgs_memory"));
    let mut alm_cache = AlmCache::new(panoc_cache, n1, n2);
    let mut alm = AlmOptimizer::new(&mut alm_cache, problem)
        .with_delta_tolerance(settings.feasibility_tol)
        .with_epsilon_tolerance(eps)
        .with_max_outer_iterations(at.max_outer)
        .with_max_inner_iterations(opts.usize("inner_max_iter"))
        .with_initial_penalty(at.c0)
        .with_penalty_update_factor(opts.f64("penalty_update_factor"))
        .with_sufficient_decrease_coefficient(opts.f64("sufficient_decrease"))
        .with_inner_tolerance_update_factor(opts.f64("inner_tol_update_factor"))
        .with_initial_inner_tolerance(opts.f64("initial_inner_tol").max(eps));
    if let Some(d) = at.time {
        alm = alm.with_max_duration(d);
    }
    if let (Some(y), true) = (&at.y0, n1 > 0) {
        alm = alm.with_initial_lagrange_multipliers(y);
    }
    let mut u = at.x0.clone();
    match alm.solve(&mut u) {
        Ok(st) => Ok(alm_run(&st, u)),
        Err(e) => failed(setup, trace, e),
    }
}

/// The [`Run`] of OpEn's augmented Lagrangian status `st` at its point `u`.
fn alm_run(st: &AlmOptimizerStatus, u: Vec<f64>) -> Run {
    Run {
        claim: claim_of(st.exit_status()),
        x: u,
        y: st.lagrange_multipliers().clone(),
        penalty: st.penalty(),
        outer: st.num_outer_iterations(),
        inner: st.num_inner_iterations(),
        summary: format!(
            "OpEn: {:?}, {} outer / {} inner iterations, c = {:.1e}, ||dy||/c = {:.2e}, ||F2|| = {:.2e}, last fixed-point residual {:.2e}",
            st.exit_status(),
            st.num_outer_iterations(),
            st.num_inner_iterations(),
            st.penalty(),
            st.delta_y_norm_over_c(),
            st.f2_norm(),
            st.last_problem_norm_fpr()
        ),
    }
}
