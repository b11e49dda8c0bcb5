//! The built-in SQP backend.
//!
//! A line-search SQP method with elastic (Sl1QP-style) convex QP subproblems:
//!
//! * **Hessian** ([`HessianMode::Exact`]): the exact Hessian of the
//!   Lagrangian `H`. If its dense Cholesky fails, by default (option
//!   `hessian_modification = eigen`, dense path) its eigenvalues below
//!   `1e-8` of the largest diagonal are raised to their absolute value, per
//!   connected block of its pattern ([`crate::dense::modify_eigen`]): the
//!   directions of positive curvature keep their exact curvature. With
//!   `hessian_modification = shift` (and always on the sparse path), first
//!   `H + rho * (J_A'J_A + sum_{j in V} e_j e_j')` is tried for increasing
//!   `rho`, with `A` the equality rows and the rows carrying a multiplier and
//!   `V` the fixed variables and bounds carrying a multiplier: on the active
//!   face this only adds a constant to the QP objective, so when the active
//!   set is right the step is the Newton step of the original QP (fast local
//!   convergence where only the *reduced* Hessian is positive definite, which
//!   is what Ipopt's inertia test checks); the QP multipliers are corrected
//!   for the shift. If no `rho` works, `delta * I` is added on top (Ipopt's
//!   schedule 1e-4 / x100 / x8 / last/3, the bracket then narrowed
//!   geometrically) until the Cholesky succeeds, i.e. the model is always
//!   positive definite. Option `convexify = false` gives plain `H + delta I`.
//!   [`HessianMode::DampedBfgs`]: dense BFGS with Powell damping
//!   (theta = 0.8 rule), Shanno-Phua initial scaling, reset on QP failure.
//! * **Subproblem**: first the plain QP `min 1/2 d'Hd + g'd` subject to the
//!   linearized rows and `x_l <= x + d <= x_u` (intersected with the step
//!   box), by the dense dual active-set method of [`crate::dual_qp`]
//!   (Goldfarb-Idnani): exact, over every row, and cheap where thousands of
//!   rows are inactive, because a row that never becomes violated costs one
//!   sparse dot product per active-set change; each QP starts from the
//!   last one's active set (the first QP of a warm-started solve from the
//!   rows and bounds whose warm multipliers are nonzero). On fleets (from
//!   200 variables, option `qp_blocks`) the same QP is solved block by
//!   block where the Hessian is block diagonal, the blocks tied by a dual
//!   Newton method on the timing rows ([`crate::block_qp`]; the dense
//!   method when it does not converge within its budget). Its step is the
//!   step of the
//!   elastic QP below for every `nu >= |lambda|_inf`, and `nu` is raised to
//!   that. When the linearization is inconsistent (or the method fails) the
//!   step comes from the elastic QP
//!   `min 1/2 d'Hd + g'd + nu * sum(t)` subject to the linearized rows relaxed
//!   by nonnegative elastic slacks `t` on the rows violated at `d = 0` (one
//!   per inequality row, two per equality row; equalities in clarabel's
//!   zero cone), the other rows and the bounds hard, solved by clarabel: the
//!   iterates stay inside the bounds, so `d = 0` with the slacks at the
//!   violations is feasible and that QP is feasible and bounded at every
//!   iterate, and its value is the l1-penalty model. Option
//!   `qp = clarabel` uses the elastic QP only. Rows and bounds with an
//!   infinite side skip that side; fixed variables (`x_l == x_u`) are
//!   equalities `d_j = 0`.
//! * **Globalization**: backtracking line search with the filter of Waechter
//!   and Biegler (theta = l1 violation; switching condition, Armijo on `f`
//!   for f-type steps, filter augmented on h-type steps), falling back on
//!   the l1 exact penalty `f + nu * ||viol||_1` (Armijo) when the filter
//!   search fails; option `line_search = merit` uses the merit test only.
//!   The filter matters on the trajectory problems: rows with very different
//!   scales (speed rows ~1e4, obstacles ~1) make a single-`nu` merit reject
//!   good Newton steps for second-order violations of rows with tiny
//!   multipliers. When the full step is rejected with no decrease of the
//!   violation, up to four second-order corrections (re-linearizing at the
//!   trial point) are tried (Maratos effect). After a backtracking search
//!   the next QP gets a step box `|d|_inf <= radius` (twice the accepted
//!   step, at most a factor 4 smaller than before, doubled after full steps
//!   that reach it, dropped when large); box multipliers are not reported
//!   as bound multipliers.
//! * **Penalty** (QP slack weight and merit): steering rule (Byrd, Nocedal,
//!   Waltz): when the QP leaves slacks nonzero, a QP with a very large
//!   penalty measures the best achievable linearized decrease of the
//!   violation, and `nu` is raised by factors of 10 until the step achieves
//!   all of it (consistent linearization) or a tenth of it (inconsistent);
//!   also `nu >= 1.1 ||lambda_QP||_inf`. `nu` never decreases.
//! * **Row screening**: only rows that are equalities, violated, carry a
//!   multiplier, or lie within `||J_i||_1 * r` of a bound (`r` = three times
//!   the last QP step; 1 at iteration 0) enter the QP. After each QP
//!   every omitted row is checked against the linearization at the step;
//!   violated ones are added and the QP re-solved, so the reduced QP has the
//!   solution of the full QP. Merit, filter and convergence test always use
//!   all rows.
//! * **Convergence**: `max_violation <= feasibility_tol`, Ipopt-scaled
//!   stationarity `||grad f + J'lambda + z||_inf / s_d <= optimality_tol`
//!   with `s_d = max(100, (||lambda||_1 + ||z||_1) / (m + n)) / 100`, and
//!   complementarity (multiplier times distance to its bound, wrong-sign
//!   multipliers counted in full) `<= optimality_tol * s_d`. Checked with the
//!   current multipliers and again with the QP multipliers at the current
//!   point.
//! * **Infeasibility**: when the linearization is inconsistent and the best
//!   achievable linearized decrease of the violation is (relatively) zero at
//!   three consecutive iterates with violation above tolerance, or the line
//!   search fails there with a maximal penalty, the point is a stationary
//!   point of the violation: [`Status::LocallyInfeasible`].
//! * **Evaluation errors**: non-finite values at a trial point are
//!   backtracked (also when the gradient or Jacobian of an accepted point is
//!   non-finite); [`Status::EvaluationError`] only when the starting point,
//!   the current Hessian, or every backtracked point is non-finite.
//!
//! * **Linear algebra** (option `linear_algebra`, `dense`/`sparse`/`auto`,
//!   default `auto` = sparse from 4000 variables on): the dense path above,
//!   or the sparse path for fleets: the Hessian of the Lagrangian is kept
//!   on its numerical nonzeros (block diagonal per aircraft plus the pairs
//!   whose separation rows carry a multiplier), the positive-definiteness
//!   tests of the convexification and of the `delta I` schedule are sparse
//!   Cholesky factorizations ([`crate::sparse`], faer, one symbolic analysis
//!   per iteration), and the QP is solved by the sparse primal-dual
//!   interior-point method of [`crate::ipm_qp`] over screened rows (radius
//!   at most 0.01) with the same row generation as the clarabel QP, so that
//!   its step is the full QP's; it falls back on the elastic QP like the
//!   dual active-set method. Nothing of size `n x n` is formed.
//!
//! Backend-specific options (`Settings::options`): `qp` (`dual`/`clarabel`,
//! default `dual`; with sparse linear algebra `dual` means the sparse
//! interior-point QP), `linear_algebra`, `screening` (of the clarabel QP's rows),
//! `second_order_correction`, `convexify` (`true`/`false`, default `true`),
//! `line_search` (`filter`/`merit`, default `filter`), `penalty_init`
//! (default 1), `penalty_max` (default 1e10), `elastic_step_bound`
//! (default 1, in the scaled variables); the table is
//! [`crate::options::SQP`], and an unknown key or a bad value is an error
//! listing the known keys. The backend is deterministic
//! (no hashing, threads or randomness; clarabel runs single-threaded).

// Dense and index-coupled numerical loops read clearer with indices.
#![allow(clippy::needless_range_loop)]

use crate::api::*;
use crate::dense::Cholesky;
use crate::dual_qp::DualQpError;
use crate::sparse::{SpSym, SparseChol};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use ctp_autodiff::Nlp;
use std::time::Instant;

/// The built-in SQP backend (name `sqp`).
pub struct Sqp;

impl Solver for Sqp {
    fn name(&self) -> &'static str {
        "sqp"
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        Options::parse(settings).map(|_| ())
    }

    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        let opts = Options::parse(settings)?;
        check_problem(nlp)?;
        if settings.warm_start {
            if let Some(w) = warm {
                if w.lambda.len() != nlp.num_cons() || w.z.len() != nlp.num_vars() {
                    return Err(SolverError::InvalidProblem(format!(
                        "warm start has {} constraint and {} bound multipliers, the problem has {} rows and {} variables",
                        w.lambda.len(),
                        w.z.len(),
                        nlp.num_cons(),
                        nlp.num_vars()
                    )));
                }
            }
        }
        let warm = if settings.warm_start { warm } else { None };
        SqpRun::new(nlp, settings, opts, warm).run()
    }
}

/// Backend-specific options.
#[derive(Clone, Debug)]
struct Options {
    /// QP solver: the dense dual active-set method first (clarabel's elastic
    /// QP when its linearization is inconsistent), or clarabel only.
    dual_qp: bool,
    /// The dual QP block by block ([`crate::block_qp`]).
    qp_blocks: bool,
    /// Dense path, from [`COLD_IPM_MIN_VARS`]: a QP without an active set
    /// to start from by the sparse interior-point method.
    cold_ipm: bool,
    screening: bool,
    soc: bool,
    /// Dense path: eigenvalue modification of an indefinite Hessian (else
    /// the `rho J_A'J_A` convexification and the diagonal shift).
    eigen: bool,
    convexify: bool,
    filter: bool,
    penalty_init: f64,
    penalty_max: f64,
    /// Bound on `|d|_inf` (scaled variables: km, 100 s) of the elastic
    /// QP's step (option `elastic_step_bound`), on top of the line
    /// search's step bound. The elastic QP is the one of an inconsistent
    /// linearization (or of a plain QP the other methods could not solve),
    /// and its step is the least trustworthy. On 32 generated aircraft with
    /// every separation row (N_c = 25, m = 20) the first one, unbounded,
    /// moved the control points by 8.6 scaled units and took the largest
    /// violation from 2.3 to 1650 (the filter accepts up to 1e4 times the
    /// start's); each QP after it factored a matrix dense in all 1952
    /// variables, and the solve made 2 iterations in 60 s. With the bound
    /// 1 it made 245 iterations in a 90 s limit. Bounds 0.5 / 1 / 2 / none,
    /// one run each, every separation row, single solves: 8 aircraft at
    /// N_c = 100 converge in 41 / 25 / 55 / 27 iterations (3.8 / 1.8 / 4.3
    /// / 7.1 s); 16 aircraft at N_c = 25 in 125 / 94 / 130 / 82 (10.8 /
    /// 7.5 / 16.0 / 8.4 s, J within 0.9 %). The bundled scenarios (single
    /// solves and pipelines), 4 aircraft and the default pipeline on 16
    /// gave the same iterations and J with the bound 1 as without.
    elastic_radius: f64,
    /// Feasibility steps at stationary but infeasible iterates
    /// ([`SqpRun::feasibility_step`]).
    feasibility_steps: bool,
    /// Linear algebra of the exact-Hessian model and its QP.
    linalg: LinAlg,
}

/// Dense (dense Cholesky tests, dual active-set QP) or sparse (sparse
/// Cholesky tests, sparse interior-point QP) linear algebra; `Auto` picks
/// sparse from [`SPARSE_AUTO_N`] variables on.
#[derive(Clone, Copy, Debug, PartialEq)]
enum LinAlg {
    Dense,
    Sparse,
    Auto,
}

/// Largest screening radius of the sparse path (scaled units; the row
/// generation adds the rows the step violates): rows far from their
/// bounds would only fill the sparse factor.
const SPARSE_MAX_RADIUS: f64 = 0.01;

/// Screening radius of the first iteration (scaled units), before any
/// step has set it to three times the last step. Row generation adds every
/// omitted row the step violates, so the QP solved is the full one; the
/// radius only decides how much the first QP starts with. With every row
/// (an infinite radius), the first iteration of a generated 8-aircraft
/// solve with every obstacle row kept (29619 rows; its linearization is
/// inconsistent, so the elastic QP is clarabel's) took 6.8 s of 15.3; with
/// radius 1 (or 3) it takes 1.5 s, with the same step and the same 147
/// iterations.
const INITIAL_SCREENING_RADIUS: f64 = 1.0;

/// Variables from which `linear_algebra = auto` chooses the sparse path.
/// Its iterations are cheaper from about 300 variables on; its exact tail
/// (the dual active-set QP from the first nearly feasible, nearly
/// stationary iterate on) makes it converge where the interior-point QP
/// alone stalled, and the interior-point tolerance of 1e-13 keeps its steps
/// as exact as the dense path's. Measured on generated fleets (seed 1,
/// m = 20, one other solve running): 8 aircraft, N_c = 100, one solve:
/// sparse 200 + 9 iterations in 15.0 s, dense 188 + 10 in 12.0 s; 16
/// aircraft, default pipeline to N_c = 100: sparse converged and verified
/// in 140 s, dense in 192 s (the same J; after the dual active-set QP's
/// faster updates, on a quiet machine: 131 s and 173 s). With the dense
/// path's eigenvalue modification and warm-started QPs the dense path
/// takes 98 s (183 iterations, J 3.106129) against the sparse path's
/// 111 s (412 iterations, J 3.106048, its exact tail's QPs warm-started as
/// well; 131 s before); the same modification on the sparse path
/// (its interior-point QP) led the 16-aircraft pipeline to a worse local
/// optimum (J 3.58) and was left out. Since the dual QP goes block by
/// block ([`crate::block_qp`]) and a warm-started solve's first QP starts
/// from the warm multipliers' active set, the dense path takes 7-9 s on 16
/// aircraft and 75.8 s on 32 (1952 variables, default pipeline, verified,
/// J 6.067826), where the sparse path had not finished the N_c = 100 grid
/// after 450 s. So `auto` takes the dense path up to 4000 variables (65
/// aircraft at m = 20; measured up to 32; the dense Hessian of 4000
/// variables takes 128 MB).
const SPARSE_AUTO_N: usize = 4000;
/// Dense path: from this many variables a QP without an active set to
/// start from goes to the sparse interior-point method (option `cold_qp`).
const COLD_IPM_MIN_VARS: usize = 1000;

/// The sparse path switches to its exact tail ([`SqpRun::exact_tail`]) at
/// the first iterate with a violation at most `TAIL_VIOL` and a scaled
/// stationarity at most `TAIL_STAT`.
const TAIL_VIOL: f64 = 1e-6;
const TAIL_STAT: f64 = 1e-2;
/// Largest violation at which a stationary iterate takes a feasibility
/// step ([`SqpRun::feasibility_step`]).
const FEASIBILITY_STEP_MAX_VIOL: f64 = 1e-2;
/// Dense path: up to this l1 violation an indefinite exact Hessian is
/// first convexified by `rho J_A'J_A` on its failing blocks
/// ([`crate::dense::convexify_blocks`], the rows active in the last QP);
/// the eigenvalue modification takes the blocks where that fails and the
/// iterates farther from feasibility (where the active set is still
/// moving). The QP's step is then the exact Hessian's on the active face,
/// where the eigenvalue modification also changes the curvature along the
/// face. On the CI suite (12 generated cases, 2-3 aircraft, N_c 25-50,
/// m = 12, default pipeline) the SQP took 419 iterations in all instead of
/// 603 (every case fewer or the same, the same J but one 0.02 % higher);
/// with the convexification at every iterate 460, up to 1e-1 444, up to
/// 1e-3 462. Single solves at N_c = 100 (m = 20, every row): 4 aircraft 32
/// -> 25 iterations, 8 aircraft 25 -> 21; the default pipeline on 16
/// aircraft 80 -> 69 (the same J); 32 aircraft within reach at N_c = 200
/// 105 -> 82 (J 6.067364 -> 6.067363); scenarios 1 and 2 and 32 aircraft
/// (default pipeline, every row at N_c = 25) unchanged. One run each.
const CONVEXIFY_MAX_VIOL: f64 = 1e-2;

impl Options {
    /// The SQP's options through the shared table ([`crate::options::SQP`]):
    /// an unknown key or a bad value is an error listing the known keys.
    fn parse(s: &Settings) -> Result<Self, SolverError> {
        let mut o = Options {
            dual_qp: true,
            qp_blocks: true,
            cold_ipm: true,
            screening: true,
            soc: true,
            eigen: true,
            convexify: true,
            filter: true,
            penalty_init: 1.0,
            penalty_max: 1e10,
            elastic_radius: 1.0,
            feasibility_steps: true,
            linalg: LinAlg::Auto,
        };
        for (spec, v) in crate::options::parse("sqp", &s.options)? {
            match spec.name {
                "screening" => o.screening = v.as_bool(),
                "qp" => o.dual_qp = v.as_str() == "dual",
                "qp_blocks" => o.qp_blocks = v.as_bool(),
                "cold_qp" => o.cold_ipm = v.as_str() == "ipm",
                "second_order_correction" => o.soc = v.as_bool(),
                "convexify" => o.convexify = v.as_bool(),
                "hessian_modification" => o.eigen = v.as_str() == "eigen",
                "line_search" => o.filter = v.as_str() == "filter",
                "penalty_init" => o.penalty_init = v.as_f64(),
                "penalty_max" => o.penalty_max = v.as_f64(),
                "elastic_step_bound" => o.elastic_radius = v.as_f64(),
                "feasibility_steps" => o.feasibility_steps = v.as_bool(),
                "linear_algebra" => {
                    o.linalg = match v.as_str() {
                        "dense" => LinAlg::Dense,
                        "sparse" => LinAlg::Sparse,
                        _ => LinAlg::Auto,
                    }
                }
                other => unreachable!("sqp option table and parser disagree on `{other}`"),
            }
        }
        if o.penalty_max < o.penalty_init {
            return Err(SolverError::InvalidSetting {
                name: "penalty_max",
                reason: format!("must be >= penalty_init ({})", o.penalty_init),
            });
        }
        Ok(o)
    }
}

fn check_problem(nlp: &dyn Nlp) -> Result<(), SolverError> {
    let n = nlp.num_vars();
    let m = nlp.num_cons();
    let (xl, xu) = nlp.var_bounds();
    let (gl, gu) = nlp.con_bounds();
    if xl.len() != n || xu.len() != n || nlp.initial_point().len() != n {
        return Err(SolverError::InvalidProblem(
            "variable bounds / initial point do not match num_vars".into(),
        ));
    }
    if gl.len() != m || gu.len() != m {
        return Err(SolverError::InvalidProblem(
            "row bounds do not match num_cons".into(),
        ));
    }
    for i in 0..n {
        if xl[i].is_nan()
            || xu[i].is_nan()
            || xl[i] > xu[i]
            || xl[i] == f64::INFINITY
            || xu[i] == f64::NEG_INFINITY
        {
            return Err(SolverError::InvalidProblem(format!(
                "variable {} has bounds [{}, {}]",
                nlp.var_name(i),
                xl[i],
                xu[i]
            )));
        }
    }
    for i in 0..m {
        if gl[i].is_nan()
            || gu[i].is_nan()
            || gl[i] > gu[i]
            || gl[i] == f64::INFINITY
            || gu[i] == f64::NEG_INFINITY
        {
            return Err(SolverError::InvalidProblem(format!(
                "row {} has bounds [{}, {}]",
                nlp.con_name(i),
                gl[i],
                gu[i]
            )));
        }
    }
    let js = nlp.jacobian_structure();
    if js.rows.len() != js.cols.len()
        || js.rows.iter().any(|&r| r >= m)
        || js.cols.iter().any(|&c| c >= n)
    {
        return Err(SolverError::InvalidProblem(
            "Jacobian structure out of range".into(),
        ));
    }
    let hs = nlp.hessian_structure();
    if hs.rows.len() != hs.cols.len()
        || hs.rows.iter().any(|&r| r >= n)
        || hs.cols.iter().any(|&c| c >= n)
    {
        return Err(SolverError::InvalidProblem(
            "Hessian structure out of range".into(),
        ));
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Evaluations with counting and timing.

struct Evaluator<'a> {
    nlp: &'a dyn Nlp,
    stats: EvalStats,
}

impl<'a> Evaluator<'a> {
    fn timed<R>(&mut self, f: impl FnOnce(&dyn Nlp) -> R) -> R {
        let t = Instant::now();
        let r = f(self.nlp);
        self.stats.eval_time_s += t.elapsed().as_secs_f64();
        r
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        self.stats.objective += 1;
        self.timed(|p| p.objective(x))
    }
    fn gradient(&mut self, x: &[f64], out: &mut [f64]) {
        self.stats.gradient += 1;
        self.timed(|p| p.gradient(x, out))
    }
    fn constraints(&mut self, x: &[f64], out: &mut [f64]) {
        self.stats.constraints += 1;
        if out.is_empty() {
            return;
        }
        self.timed(|p| p.constraints(x, out))
    }
    fn jacobian(&mut self, x: &[f64], out: &mut [f64]) {
        self.stats.jacobian += 1;
        if out.is_empty() {
            return;
        }
        self.timed(|p| p.jacobian_values(x, out))
    }
    fn hessian(&mut self, x: &[f64], lambda: &[f64], out: &mut [f64]) {
        self.stats.hessian += 1;
        self.timed(|p| p.hessian_values(x, 1.0, lambda, out))
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|a| a.is_finite())
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, &b| a.max(b.abs()))
}

// ---------------------------------------------------------------------------
// Row-wise access to the COO Jacobian.

struct Csr {
    ptr: Vec<usize>,
    col: Vec<usize>,
    /// Index of each entry in the COO value array.
    src: Vec<usize>,
}

impl Csr {
    fn new(m: usize, rows: &[usize], cols: &[usize]) -> Self {
        let mut count = vec![0usize; m + 1];
        for &r in rows {
            count[r + 1] += 1;
        }
        for i in 0..m {
            count[i + 1] += count[i];
        }
        let ptr = count.clone();
        let mut next = count;
        let mut col = vec![0; rows.len()];
        let mut src = vec![0; rows.len()];
        for (k, &r) in rows.iter().enumerate() {
            let p = next[r];
            col[p] = cols[k];
            src[p] = k;
            next[r] += 1;
        }
        Csr { ptr, col, src }
    }
    fn row_dot(&self, i: usize, vals: &[f64], d: &[f64]) -> f64 {
        let mut s = 0.0;
        for p in self.ptr[i]..self.ptr[i + 1] {
            s += vals[self.src[p]] * d[self.col[p]];
        }
        s
    }
    fn row_norm1(&self, i: usize, vals: &[f64]) -> f64 {
        (self.ptr[i]..self.ptr[i + 1])
            .map(|p| vals[self.src[p]].abs())
            .sum()
    }
}

/// Whether row `i` of the Jacobian values `jac` (constant `ci`, bounds
/// `lo`, `hi`) is an equality, is violated, or lies within reach of a step
/// `|d|_inf <= radius`: a row farther than `|a_i|_1 radius` from its bounds
/// stays strictly inside them for every such step.
fn within_reach(
    csr: &Csr,
    jac: &[f64],
    i: usize,
    ci: f64,
    (lo, hi): (f64, f64),
    radius: f64,
) -> bool {
    !radius.is_finite()
        || is_eq(lo, hi)
        || row_viol(ci, lo, hi) > 0.0
        || (ci - lo).min(hi - ci) <= csr.row_norm1(i, jac) * radius
}

/// `out = J' lambda` (dense).
fn jt_mul(rows: &[usize], cols: &[usize], vals: &[f64], lambda: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    for k in 0..vals.len() {
        out[cols[k]] += vals[k] * lambda[rows[k]];
    }
}

/// Violation of one row value against its bounds.
#[inline]
fn row_viol(v: f64, lo: f64, hi: f64) -> f64 {
    if v.is_nan() {
        return f64::INFINITY;
    }
    (lo - v).max(0.0) + (v - hi).max(0.0)
}

// ---------------------------------------------------------------------------
// Dense symmetric positive-definiteness test (Cholesky).

/// Cholesky of the dense symmetric `a + delta I` (row-major, `n x n`). Success
/// needs every pivot above `min_pivot`.
fn cholesky_ok(a: &[f64], n: usize, delta: f64, min_pivot: f64, work: &mut Cholesky) -> bool {
    if work.dim() != n {
        *work = Cholesky::new(n);
    }
    work.factor(a, delta, min_pivot)
}

// ---------------------------------------------------------------------------
// The QP subproblem.

#[derive(Clone, Copy)]
struct QpData<'a> {
    n: usize,
    /// Positive definite Hessian model.
    h: &'a Model,
    grad: &'a [f64],
    /// Constraint constants per row (all rows; only selected ones are read).
    c: &'a [f64],
    jac: &'a [f64],
    csr: &'a Csr,
    gl: &'a [f64],
    gu: &'a [f64],
    x: &'a [f64],
    xl: &'a [f64],
    xu: &'a [f64],
    /// Step-size box `|d|_inf <= radius` (infinite: none).
    radius: f64,
    /// Seconds left of the solve's time limit (clarabel's time limit: one
    /// elastic QP of 32 aircraft with every separation row kept ran for
    /// minutes past the solve's 60 s).
    time_left: f64,
}

impl QpData<'_> {
    /// The [`QpSol`] of the raw QP step `raw`: the step clipped so that the
    /// iterate stays exactly within the bounds (a solver may overshoot one by
    /// roundoff; fixed variables keep their value), and its measures over
    /// `rows`.
    fn step(
        &self,
        raw: &[f64],
        rows: impl IntoIterator<Item = usize>,
        lambda: Vec<f64>,
        z: Vec<f64>,
        iterations: u32,
    ) -> QpSol {
        let n = self.n;
        let d: Vec<f64> = (0..n)
            .map(|j| (self.x[j] + raw[j]).max(self.xl[j]).min(self.xu[j]) - self.x[j])
            .collect();
        let mut lin_viol = 0.0;
        for i in rows {
            let v = self.c[i] + self.csr.row_dot(i, self.jac, &d);
            lin_viol += row_viol(v, self.gl[i], self.gu[i]);
        }
        let gd: f64 = self.grad.iter().zip(&d).map(|(a, b)| a * b).sum();
        let dhd = self.h.quad(&d);
        QpSol {
            d,
            lambda,
            z,
            lin_viol,
            gd,
            dhd,
            iterations,
            elastic: false,
        }
    }
}

struct QpSol {
    d: Vec<f64>,
    /// Row multipliers, full length `m` (zero for rows not in the QP).
    lambda: Vec<f64>,
    /// Bound multipliers.
    z: Vec<f64>,
    /// l1 violation of the linearized rows at `d` (selected rows).
    lin_viol: f64,
    /// `g'd`.
    gd: f64,
    /// `d'Hd`.
    dhd: f64,
    iterations: u32,
    /// The step of the elastic QP (clarabel), not of the plain QP.
    elastic: bool,
}

fn is_eq(lo: f64, hi: f64) -> bool {
    lo == hi
}

fn solve_qp(
    q: &QpData<'_>,
    rows: &[usize],
    nu: f64,
    m: usize,
    accept_inaccurate: bool,
) -> Result<QpSol, String> {
    let n = q.n;
    // Slack layout: the rows violated at d = 0 are elastic (equality rows
    // get two slacks, inequality rows one); the others stay hard, which
    // d = 0 satisfies, so the QP is feasible and its step decreases the
    // model of the l1 merit. (Slacks on every row made the KKT system
    // of clarabel several times larger: a generated 4-aircraft solve
    // with every obstacle row spent about a third of its time in it.)
    let mut slack0 = Vec::with_capacity(rows.len());
    let mut ns = 0usize;
    for &i in rows {
        if row_viol(q.c[i], q.gl[i], q.gu[i]) > 0.0 {
            slack0.push(n + ns);
            ns += if is_eq(q.gl[i], q.gu[i]) { 2 } else { 1 };
        } else {
            slack0.push(usize::MAX);
        }
    }
    let nv = n + ns;
    // P: upper triangle of H (nonzeros) in the d block.
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    match q.h {
        Model::Dense(h) => {
            for r in 0..n {
                for c in r..n {
                    let v = h[r * n + c];
                    if v != 0.0 {
                        pi.push(r);
                        pj.push(c);
                        pv.push(v);
                    }
                }
            }
        }
        Model::Sparse(h) => {
            for c in 0..n {
                for p in h.col_ptr[c]..h.col_ptr[c + 1] {
                    if h.val[p] != 0.0 {
                        pi.push(h.row_idx[p]);
                        pj.push(c);
                        pv.push(h.val[p]);
                    }
                }
            }
        }
    }
    let p = CscMatrix::new_from_triplets(nv, nv, pi, pj, pv);
    let mut qv = vec![nu; nv];
    qv[..n].copy_from_slice(q.grad);

    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut nrow = 0usize;
    let push_row = |ai: &mut Vec<usize>,
                    aj: &mut Vec<usize>,
                    av: &mut Vec<f64>,
                    row: usize,
                    i: usize,
                    sign: f64| {
        for k in q.csr.ptr[i]..q.csr.ptr[i + 1] {
            ai.push(row);
            aj.push(q.csr.col[k]);
            av.push(sign * q.jac[q.csr.src[k]]);
        }
    };
    // Zero cone: equality rows  J d - p + s = e - c ; fixed variables d = 0.
    let mut eq_row = vec![usize::MAX; rows.len()];
    for (a, &i) in rows.iter().enumerate() {
        if is_eq(q.gl[i], q.gu[i]) {
            push_row(&mut ai, &mut aj, &mut av, nrow, i, 1.0);
            if slack0[a] != usize::MAX {
                ai.push(nrow);
                aj.push(slack0[a]);
                av.push(-1.0);
                ai.push(nrow);
                aj.push(slack0[a] + 1);
                av.push(1.0);
            }
            b.push(q.gl[i] - q.c[i]);
            eq_row[a] = nrow;
            nrow += 1;
        }
    }
    let mut fixed_row = vec![usize::MAX; n];
    for j in 0..n {
        if q.xl[j] == q.xu[j] {
            ai.push(nrow);
            aj.push(j);
            av.push(1.0);
            b.push(q.xl[j] - q.x[j]);
            fixed_row[j] = nrow;
            nrow += 1;
        }
    }
    let nzero = nrow;
    // Nonnegative cone.
    let mut lo_row = vec![usize::MAX; rows.len()];
    let mut hi_row = vec![usize::MAX; rows.len()];
    for (a, &i) in rows.iter().enumerate() {
        if is_eq(q.gl[i], q.gu[i]) {
            continue;
        }
        if q.gl[i].is_finite() {
            // c + J d + t >= gl  <=>  -J d - t <= c - gl
            push_row(&mut ai, &mut aj, &mut av, nrow, i, -1.0);
            if slack0[a] != usize::MAX {
                ai.push(nrow);
                aj.push(slack0[a]);
                av.push(-1.0);
            }
            b.push(q.c[i] - q.gl[i]);
            lo_row[a] = nrow;
            nrow += 1;
        }
        if q.gu[i].is_finite() {
            // c + J d - t <= gu  <=>  J d - t <= gu - c
            push_row(&mut ai, &mut aj, &mut av, nrow, i, 1.0);
            if slack0[a] != usize::MAX {
                ai.push(nrow);
                aj.push(slack0[a]);
                av.push(-1.0);
            }
            b.push(q.gu[i] - q.c[i]);
            hi_row[a] = nrow;
            nrow += 1;
        }
    }
    for s in n..nv {
        ai.push(nrow);
        aj.push(s);
        av.push(-1.0);
        b.push(0.0);
        nrow += 1;
    }
    // Bounds x_l <= x + d <= x_u, intersected with the box |d|_inf <= radius
    // (the step-size safeguard). Multipliers of box sides are not bound
    // multipliers and are dropped.
    let mut xlo_row = vec![usize::MAX; n];
    let mut xhi_row = vec![usize::MAX; n];
    for j in 0..n {
        if q.xl[j] == q.xu[j] {
            continue;
        }
        let lo_gap = (q.x[j] - q.xl[j]).max(0.0);
        let hi_gap = (q.xu[j] - q.x[j]).max(0.0);
        if lo_gap.min(q.radius).is_finite() {
            ai.push(nrow);
            aj.push(j);
            av.push(-1.0);
            b.push(lo_gap.min(q.radius));
            if lo_gap <= q.radius {
                xlo_row[j] = nrow;
            }
            nrow += 1;
        }
        if hi_gap.min(q.radius).is_finite() {
            ai.push(nrow);
            aj.push(j);
            av.push(1.0);
            b.push(hi_gap.min(q.radius));
            if hi_gap <= q.radius {
                xhi_row[j] = nrow;
            }
            nrow += 1;
        }
    }
    let a = CscMatrix::new_from_triplets(nrow, nv, ai, aj, av);
    let mut cones = Vec::new();
    if nzero > 0 {
        cones.push(SupportedConeT::ZeroConeT(nzero));
    }
    if nrow > nzero {
        cones.push(SupportedConeT::NonnegativeConeT(nrow - nzero));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .tol_ktratio(1e-8)
        .max_threads(1)
        .time_limit(q.time_left)
        .build()
        .map_err(|e| format!("clarabel settings: {e}"))?;
    let mut solver = DefaultSolver::new(&p, &qv, &a, &b, &cones, settings)
        .map_err(|e| format!("clarabel setup: {e:?}"))?;
    solver.solve();
    let sol = &solver.solution;
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        // Last resort (after retries): an inaccurate interior-point iterate
        // is still a usable direction; the line search checks the merit.
        SolverStatus::InsufficientProgress
        | SolverStatus::MaxIterations
        | SolverStatus::NumericalError
            if accept_inaccurate => {}
        s => return Err(format!("QP status {s:?}")),
    }
    if !all_finite(&sol.x) || !all_finite(&sol.z) {
        return Err("QP returned non-finite values".into());
    }
    let zz = &sol.z;
    let mut lambda = vec![0.0; m];
    for (a, &i) in rows.iter().enumerate() {
        let mut l = 0.0;
        if eq_row[a] != usize::MAX {
            l += zz[eq_row[a]];
        }
        if lo_row[a] != usize::MAX {
            l -= zz[lo_row[a]];
        }
        if hi_row[a] != usize::MAX {
            l += zz[hi_row[a]];
        }
        lambda[i] = l;
    }
    let mut z = vec![0.0; n];
    for j in 0..n {
        if fixed_row[j] != usize::MAX {
            z[j] += zz[fixed_row[j]];
        }
        if xlo_row[j] != usize::MAX {
            z[j] -= zz[xlo_row[j]];
        }
        if xhi_row[j] != usize::MAX {
            z[j] += zz[xhi_row[j]];
        }
    }
    let mut step = q.step(&sol.x[..n], rows.iter().copied(), lambda, z, sol.iterations);
    step.elastic = true;
    Ok(step)
}

/// The QP without elastic slacks by the dual active-set method, over every
/// row (rows that never become violated cost one dot product per
/// active-set change). `None` when the linearization is inconsistent (or
/// the method fails): then the elastic QP decides. When it succeeds its
/// step is the elastic QP's step for any `nu >= |lambda|_inf`, and the
/// caller raises `nu` to that.
///
/// `warm` is the active set of the last dual QP of this solve (the method
/// starts from it); the solution's active set is returned for the next.
fn solve_qp_dual(
    q: &QpData<'_>,
    m: usize,
    print_level: u8,
    warm: &[crate::dual_qp::Con],
    blocks: bool,
    lambda0: &[f64],
) -> Option<(QpSol, Vec<crate::dual_qp::Con>)> {
    let lo: Vec<f64> = q.gl.iter().zip(q.c).map(|(b, c)| b - c).collect();
    let hi: Vec<f64> = q.gu.iter().zip(q.c).map(|(b, c)| b - c).collect();
    let (dl, du) = step_bounds(q);
    let rows = crate::dual_qp::Rows {
        ptr: &q.csr.ptr,
        col: &q.csr.col,
        src: &q.csr.src,
        val: q.jac,
        lo: &lo,
        hi: &hi,
    };
    let Model::Dense(h) = q.h else {
        return None;
    };
    let sol = if blocks {
        let (sol, by_blocks) = crate::block_qp::solve(h, q.grad, &rows, &dl, &du, warm, lambda0);
        if by_blocks && print_level >= 2 {
            eprintln!("sqp:   dual QP solved block by block");
        }
        sol
    } else {
        crate::dual_qp::solve(h, q.grad, &rows, &dl, &du, warm)
    };
    let sol = match sol {
        Ok(s) => s,
        Err(e) => {
            if print_level >= 2 {
                eprintln!("sqp:   dual QP: {e:?}; elastic QP instead");
            }
            return None;
        }
    };
    let z = true_bound_multipliers(q, sol.z);
    Some((
        q.step(&sol.d, 0..m, sol.lambda, z, sol.iterations),
        sol.active,
    ))
}

/// The first dual QP's active-set guess from warm-start multipliers (a
/// pipeline stage carries the last stage's): the inequality rows and the
/// bounds whose multiplier is above `1e-6` of the largest, on the side its
/// sign says (the convention of [`crate::dual_qp::DualQpSol`]). Without it
/// every stage's first QP started from the unconstrained minimum: on 16
/// aircraft, N_c = 100, 9500-15000 active-set changes and 3-4 s each,
/// against about 740 changes and 0.15 s from the last QP's active set.
fn active_guess(nlp: &dyn Nlp, w: &WarmStart) -> Vec<crate::dual_qp::Con> {
    let (gl, gu) = nlp.con_bounds();
    let (xl, xu) = nlp.var_bounds();
    active_sides(gl, gu, xl, xu, &w.lambda, &w.z, 1e-6)
}

/// The inequality rows and the bounds whose multiplier is above `rel` of
/// the largest, on the side its sign says (the convention of
/// [`crate::dual_qp::DualQpSol`]): an active set to start the dual
/// active-set method from.
fn active_sides(
    gl: &[f64],
    gu: &[f64],
    xl: &[f64],
    xu: &[f64],
    lambda: &[f64],
    z: &[f64],
    rel: f64,
) -> Vec<crate::dual_qp::Con> {
    use crate::dual_qp::Con;
    let big = norm_inf(lambda).max(norm_inf(z));
    if !big.is_finite() || big == 0.0 {
        return Vec::new();
    }
    let thresh = rel * big;
    let side = |v: f64| if v > 0.0 { -1.0 } else { 1.0 };
    let rows = lambda
        .iter()
        .enumerate()
        .filter(|&(i, v)| i < gl.len() && !is_eq(gl[i], gu[i]) && v.abs() > thresh);
    let vars = z
        .iter()
        .enumerate()
        .filter(|&(j, v)| j < xl.len() && xl[j] != xu[j] && v.abs() > thresh);
    rows.map(|(i, &v)| Con::Row(i, side(v)))
        .chain(vars.map(|(j, &v)| Con::Var(j, side(v))))
        .collect()
}

/// The QP by the sparse interior-point method of [`crate::ipm_qp`] over
/// the rows `rows` (the caller adds omitted rows the step violates). An
/// error when it fails (then the elastic QP decides).
fn solve_qp_ipm(q: &QpData<'_>, rows: &[usize], print_level: u8) -> Result<QpSol, DualQpError> {
    let Model::Sparse(h) = q.h else {
        return Err(DualQpError::NotConvex);
    };
    let lo: Vec<f64> = q.gl.iter().zip(q.c).map(|(b, c)| b - c).collect();
    let hi: Vec<f64> = q.gu.iter().zip(q.c).map(|(b, c)| b - c).collect();
    let (dl, du) = step_bounds(q);
    let qrows = crate::dual_qp::Rows {
        ptr: &q.csr.ptr,
        col: &q.csr.col,
        src: &q.csr.src,
        val: q.jac,
        lo: &lo,
        hi: &hi,
    };
    let sol = crate::ipm_qp::solve(h, q.grad, &qrows, rows, &dl, &du).inspect_err(|e| {
        if print_level >= 2 {
            eprintln!("sqp:   sparse IPM QP: {e:?}; elastic QP instead");
        }
    })?;
    let z = true_bound_multipliers(q, sol.z);
    Ok(q.step(&sol.d, rows.iter().copied(), sol.lambda, z, sol.iterations))
}

/// Bounds of the step: `x_l <= x + d <= x_u` within the box
/// `|d|_inf <= radius`; fixed variables `d_j = 0`.
fn step_bounds(q: &QpData<'_>) -> (Vec<f64>, Vec<f64>) {
    let n = q.n;
    let r = q.radius;
    let mut dl = vec![0.0; n];
    let mut du = vec![0.0; n];
    for j in 0..n {
        if q.xl[j] == q.xu[j] {
            continue;
        }
        dl[j] = (q.xl[j] - q.x[j]).min(0.0).max(-r);
        du[j] = (q.xu[j] - q.x[j]).max(0.0).min(r);
    }
    (dl, du)
}

/// Bound multipliers with the step-box sides dropped (they are not bound
/// multipliers).
fn true_bound_multipliers(q: &QpData<'_>, mut z: Vec<f64>) -> Vec<f64> {
    let r = q.radius;
    for j in 0..q.n {
        let true_bound = q.xl[j] == q.xu[j]
            || (z[j] < 0.0 && (q.x[j] - q.xl[j]).max(0.0) <= r)
            || (z[j] > 0.0 && (q.xu[j] - q.x[j]).max(0.0) <= r);
        if !true_bound {
            z[j] = 0.0;
        }
    }
    z
}

/// The positive definite Hessian model of one iteration: dense (row-major)
/// or sparse (upper triangle).
enum Model {
    Dense(Vec<f64>),
    Sparse(SpSym),
}

impl Default for Model {
    fn default() -> Self {
        Model::Dense(Vec::new())
    }
}

impl Model {
    fn quad(&self, d: &[f64]) -> f64 {
        match self {
            Model::Dense(h) => {
                let n = d.len();
                let mut dhd = 0.0;
                for r in 0..n {
                    let mut s = 0.0;
                    for c in 0..n {
                        s += h[r * n + c] * d[c];
                    }
                    dhd += d[r] * s;
                }
                dhd
            }
            Model::Sparse(h) => h.quad(d),
        }
    }
    fn diag_max(&self, n: usize) -> f64 {
        match self {
            Model::Dense(h) => (0..n).map(|i| h[i * n + i].abs()).fold(0.0f64, f64::max),
            Model::Sparse(h) => h.diag_max(),
        }
    }
    fn shift(&mut self, n: usize, delta: f64) {
        match self {
            Model::Dense(h) => {
                for i in 0..n {
                    h[i * n + i] += delta;
                }
            }
            Model::Sparse(h) => h.shift(delta),
        }
    }
}

// ---------------------------------------------------------------------------
// The SQP iteration.

/// An accepted trial point: x, f, g, alpha, via second-order correction.
type Trial = (Vec<f64>, f64, Vec<f64>, f64, bool);

/// Line-search acceptance tests.
#[derive(Clone, Copy, Debug)]
enum LsMode {
    Filter,
    Merit,
}

const GAMMA_THETA: f64 = 1e-5;
const GAMMA_F: f64 = 1e-5;
const ETA: f64 = 1e-4;

/// Acceptance test of a trial point `(f, theta)` (theta = l1 violation).
#[derive(Clone, Copy, Debug)]
struct LsTest {
    mode: LsMode,
    f0: f64,
    th0: f64,
    /// `g'd` (linear model of the objective change for the full step).
    gd: f64,
    phi0: f64,
    dphi: f64,
    nu: f64,
    theta_max: f64,
    theta_min: f64,
    tiny: bool,
}

impl LsTest {
    /// Waechter-Biegler switching condition (s_theta = 1.1, s_f = 2.3, delta = 1).
    fn switching(&self, alpha: f64) -> bool {
        self.gd < 0.0 && alpha * (-self.gd).powf(2.3) > self.th0.powf(1.1)
    }
    fn armijo_f(&self, f: f64, alpha: f64) -> bool {
        f <= self.f0 + ETA * alpha * self.gd + 1e-14 * self.f0.abs().max(1.0)
    }
    fn accepts(&self, filter: &[(f64, f64)], f: f64, th: f64, alpha: f64) -> bool {
        if self.tiny {
            return true;
        }
        match self.mode {
            LsMode::Merit => {
                f + self.nu * th
                    <= self.phi0 + ETA * alpha * self.dphi + 1e-14 * self.phi0.abs().max(1.0)
            }
            LsMode::Filter => {
                if th > self.theta_max {
                    return false;
                }
                if filter.iter().any(|&(tf, ff)| th >= tf && f >= ff) {
                    return false;
                }
                if self.th0 <= self.theta_min && self.switching(alpha) {
                    return self.armijo_f(f, alpha);
                }
                th <= (1.0 - GAMMA_THETA) * self.th0 || f <= self.f0 - GAMMA_F * self.th0
            }
        }
    }
    /// Whether an accepted step adds the current point to the filter.
    fn augments_filter(&self, f: f64, alpha: f64) -> bool {
        match self.mode {
            LsMode::Merit => false,
            LsMode::Filter => !(self.switching(alpha) && self.armijo_f(f, alpha)),
        }
    }
}

/// Most second-order corrections per iteration.
const MAX_SOC: usize = 4;

/// How the Hessian model was made positive definite.
enum Reg {
    /// Not needed (or BFGS).
    None,
    /// `H + delta I`.
    Delta(f64),
    /// Eigenvalues raised, by at most `added`
    /// ([`crate::dense::modify_eigen`]).
    Eigen { added: f64 },
    /// `H + rho (J_A'J_A + sum_{j in V} e_j e_j') + delta I`.
    Convex {
        rho: f64,
        rows: Vec<usize>,
        vars: Vec<usize>,
        delta: f64,
    },
}

#[derive(Clone)]
struct Kkt {
    viol: f64,
    stat: f64,
    stat_scaled: f64,
    compl: f64,
    s_d: f64,
}

struct SqpRun<'a> {
    nlp: &'a dyn Nlp,
    settings: &'a Settings,
    opts: Options,
    ev: Evaluator<'a>,
    start: Instant,
    n: usize,
    m: usize,
    csr: Csr,
    x: Vec<f64>,
    f: f64,
    grad: Vec<f64>,
    c: Vec<f64>,
    jac: Vec<f64>,
    lambda: Vec<f64>,
    z: Vec<f64>,
    nu: f64,
    history: Vec<IterRecord>,
    /// Screening radius (infinite: all rows; [`INITIAL_SCREENING_RADIUS`]
    /// before the first step).
    radius: f64,
    delta_last: f64,
    qp_solves: usize,
    /// Step-size box of the QP (infinite until a line search backtracks).
    tr_radius: f64,
    /// Filter entries `(theta, f)`.
    filter: Vec<(f64, f64)>,
    theta_max: f64,
    theta_min: f64,
    /// Accept inaccurate QP solutions (set on the last QP retry).
    qp_accept_inaccurate: bool,
    /// KKT measures of the current iterate and multipliers, from `record`.
    kkt_cache: Option<Kkt>,
    /// The sparse path's exact tail: from the first nearly feasible,
    /// nearly stationary iterate on, the QP is solved by the dual
    /// active-set method (exact on degenerate faces) instead of the
    /// interior-point method.
    exact_tail: bool,
    /// In the exact tail, the dense copy of this iteration's (sparse)
    /// Hessian model, made once per iteration for every QP it solves
    /// (steering, second-order corrections).
    tail_dense: Option<Model>,
    /// Active set of the last dual active-set QP (its next QP starts there).
    qp_active: Vec<crate::dual_qp::Con>,
}

impl<'a> SqpRun<'a> {
    fn new(
        nlp: &'a dyn Nlp,
        settings: &'a Settings,
        opts: Options,
        warm: Option<&WarmStart>,
    ) -> Self {
        let n = nlp.num_vars();
        let m = nlp.num_cons();
        let js = nlp.jacobian_structure();
        let csr = Csr::new(m, &js.rows, &js.cols);
        let (xl, xu) = nlp.var_bounds();
        let x: Vec<f64> = nlp
            .initial_point()
            .iter()
            .enumerate()
            .map(|(i, &v)| v.max(xl[i]).min(xu[i]))
            .collect();
        let (lambda, z) = match warm {
            Some(w) => (w.lambda.clone(), w.z.clone()),
            None => (vec![0.0; m], vec![0.0; n]),
        };
        let qp_active = warm.map_or_else(Vec::new, |w| active_guess(nlp, w));
        let nu = opts
            .penalty_init
            .max(1.1 * norm_inf(&lambda))
            .min(opts.penalty_max);
        SqpRun {
            nlp,
            settings,
            opts,
            ev: Evaluator {
                nlp,
                stats: EvalStats::default(),
            },
            start: Instant::now(),
            n,
            m,
            csr,
            x,
            f: f64::NAN,
            grad: vec![0.0; n],
            c: vec![0.0; m],
            jac: vec![0.0; js.rows.len()],
            lambda,
            z,
            nu,
            history: Vec::new(),
            radius: INITIAL_SCREENING_RADIUS,
            delta_last: 0.0,
            qp_solves: 0,
            qp_accept_inaccurate: false,
            kkt_cache: None,
            exact_tail: false,
            tail_dense: None,
            qp_active,
            tr_radius: f64::INFINITY,
            filter: Vec::new(),
            theta_max: f64::INFINITY,
            theta_min: 0.0,
        }
    }

    fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn viol_l1(&self, c: &[f64]) -> f64 {
        let (gl, gu) = self.nlp.con_bounds();
        (0..self.m).map(|i| row_viol(c[i], gl[i], gu[i])).sum()
    }

    /// `J' lambda` at the current point.
    fn jt_times(&self, lambda: &[f64]) -> Vec<f64> {
        let js = self.nlp.jacobian_structure();
        let mut r = vec![0.0; self.n];
        jt_mul(&js.rows, &js.cols, &self.jac, lambda, &mut r);
        r
    }

    /// KKT measures at the current point for multipliers `lambda`, `z`.
    fn kkt(&self, lambda: &[f64], z: &[f64]) -> Kkt {
        let nlp = self.nlp;
        let mut r = self.jt_times(lambda);
        for j in 0..self.n {
            r[j] += self.grad[j] + z[j];
        }
        let stat = norm_inf(&r);
        let (gl, gu) = nlp.con_bounds();
        let (xl, xu) = nlp.var_bounds();
        let side = |mult: f64, v: f64, lo: f64, hi: f64| -> f64 {
            if mult > 0.0 {
                if hi.is_finite() {
                    mult * (hi - v).abs()
                } else {
                    mult
                }
            } else if mult < 0.0 {
                if lo.is_finite() {
                    -mult * (v - lo).abs()
                } else {
                    -mult
                }
            } else {
                0.0
            }
        };
        let mut compl: f64 = 0.0;
        for i in 0..self.m {
            compl = compl.max(side(lambda[i], self.c[i], gl[i], gu[i]));
        }
        for j in 0..self.n {
            compl = compl.max(side(z[j], self.x[j], xl[j], xu[j]));
        }
        let l1: f64 =
            lambda.iter().map(|a| a.abs()).sum::<f64>() + z.iter().map(|a| a.abs()).sum::<f64>();
        let s_max = 100.0;
        let s_d = (l1 / ((self.m + self.n).max(1) as f64)).max(s_max) / s_max;
        let viol = max_violation(nlp, &self.x, &self.c);
        Kkt {
            viol,
            stat,
            stat_scaled: stat / s_d,
            compl,
            s_d,
        }
    }

    fn converged(&self, k: &Kkt) -> bool {
        k.viol <= self.settings.feasibility_tol
            && k.stat_scaled <= self.settings.optimality_tol
            && k.compl <= self.settings.optimality_tol * k.s_d
    }

    fn record(&mut self, iter: usize, alpha: f64, reg: &Reg) {
        let k = self.kkt(&self.lambda, &self.z);
        self.kkt_cache = Some(k.clone());
        let rec = IterRecord {
            iter,
            objective: self.f,
            primal_infeasibility: k.viol,
            dual_infeasibility: k.stat,
            step_length: alpha,
            penalty: self.nu,
            elapsed_s: self.elapsed(),
        };
        if self.settings.print_level >= 1 {
            if iter.is_multiple_of(10) {
                eprintln!(
                    "{:>4}  {:>14} {:>9} {:>9} {:>6} {:>9} {:>9}",
                    "iter", "objective", "inf_pr", "inf_du", "lg(rg)", "alpha", "penalty"
                );
            }
            let lg = match reg {
                Reg::None => "-".to_string(),
                Reg::Delta(d) => format!("{:.1}", d.log10()),
                Reg::Eigen { added, .. } => format!("e{:.1}", added.log10()),
                Reg::Convex { rho, delta, .. } => {
                    if *delta > 0.0 {
                        format!("{:.1}c", delta.log10())
                    } else {
                        format!("c{:.1}", rho.log10())
                    }
                }
            };
            eprintln!(
                "{:>4}  {:>14.7e} {:>9.2e} {:>9.2e} {:>6} {:>9.2e} {:>9.2e}",
                iter,
                rec.objective,
                rec.primal_infeasibility,
                rec.dual_infeasibility,
                lg,
                alpha,
                self.nu
            );
        }
        self.history.push(rec);
    }

    /// Evaluate f, g, grad, J at `x`; `false` if anything is non-finite.
    fn eval_point(
        &mut self,
        x: &[f64],
        f: &mut f64,
        c: &mut [f64],
        grad: &mut [f64],
        jac: &mut [f64],
    ) -> bool {
        *f = self.ev.objective(x);
        self.ev.constraints(x, c);
        if !f.is_finite() || !all_finite(c) {
            return false;
        }
        self.ev.gradient(x, grad);
        self.ev.jacobian(x, jac);
        all_finite(grad) && all_finite(jac)
    }

    fn finish(
        mut self,
        status: Status,
        iterations: usize,
        message: String,
    ) -> Result<Outcome, SolverError> {
        let k = self.kkt(&self.lambda, &self.z);
        let total = self.elapsed();
        self.ev.stats.total_time_s = total;
        self.ev.stats.linalg_time_s = (total - self.ev.stats.eval_time_s).max(0.0);
        if self.settings.print_level >= 1 {
            eprintln!(
                "sqp: {status} after {iterations} iterations ({} QP solves, {:.3} s): {message}",
                self.qp_solves, total
            );
        }
        Ok(Outcome {
            solver: "sqp".into(),
            status,
            objective: self.f,
            max_violation: k.viol,
            kkt_residual: k.stat,
            x: self.x,
            lambda: self.lambda,
            z: self.z,
            iterations,
            history: self.history,
            stats: self.ev.stats,
            message,
            counters: Default::default(),
        })
    }

    /// The dense Hessian model for this iteration, positive definite.
    ///
    /// 1. The exact Hessian of the Lagrangian if its Cholesky succeeds.
    /// 2. Otherwise, by default (option `hessian_modification = eigen`), its
    ///    eigenvalues below `1e-8` of the largest diagonal are raised to
    ///    their absolute value ([`crate::dense::modify_eigen`]): the
    ///    directions of positive curvature keep the exact Hessian, so the
    ///    QP step is Newton's on them. Measured against steps 2-3 below
    ///    (default pipeline): scenario 1 125 -> 77 iterations, scenario 2
    ///    203 -> 82 (same J); the `rho J_A'J_A` term distorts the QP where
    ///    its set `A` is not the QP's active set, and with the eigenvalue
    ///    modification it only cost iterations (125 / 193 with both, the
    ///    whole matrix at every iterate). Near feasibility
    ///    ([`CONVEXIFY_MAX_VIOL`], option `convexify`), where `A` has
    ///    settled, the blocks that are not positive definite first get
    ///    `rho J_A'J_A` from their own rows of `A`
    ///    ([`crate::dense::convexify_blocks`]); the eigenvalue modification
    ///    takes over when some block stays indefinite.
    /// 3. Otherwise (`hessian_modification = shift`, option `convexify`)
    ///    `H + rho * J_A'J_A`,
    ///    with `A` the equality rows, the rows and bounds with a nonzero
    ///    multiplier, and the fixed variables, for increasing `rho`: on the
    ///    affine set `J_A d = const` this adds a constant to the QP objective,
    ///    so when the active set is right the step is the Newton step of the
    ///    original QP (fast local convergence where the reduced Hessian is
    ///    positive definite but `H` is not); the multipliers are corrected
    ///    afterwards.
    /// 4. Otherwise `H + delta I`, with Ipopt's schedule for `delta`.
    fn exact_hessian(&mut self, hbuf: &mut Vec<f64>, work: &mut Cholesky) -> Result<Reg, String> {
        let n = self.n;
        let hs = self.nlp.hessian_structure();
        let mut vals = vec![0.0; hs.rows.len()];
        let x = self.x.clone();
        let lambda = self.lambda.clone();
        self.ev.hessian(&x, &lambda, &mut vals);
        if !all_finite(&vals) {
            return Err("Hessian of the Lagrangian is not finite".into());
        }
        hbuf.clear();
        hbuf.resize(n * n, 0.0);
        for k in 0..vals.len() {
            let (r, c) = (hs.rows[k], hs.cols[k]);
            hbuf[r * n + c] += vals[k];
            if r != c {
                hbuf[c * n + r] += vals[k];
            }
        }
        let hmax = (0..n).map(|i| hbuf[i * n + i].abs()).fold(0.0f64, f64::max);
        let min_pivot = 1e-12 * hmax.max(1.0);
        if cholesky_ok(hbuf, n, 0.0, min_pivot, work) {
            return Ok(Reg::None);
        }
        if self.opts.eigen {
            // Near feasibility, first `rho J_A'J_A` on the blocks that are
            // not positive definite (the curvature on the active rows'
            // null space stays exact; `CONVEXIFY_MAX_VIOL`).
            if self.opts.convexify && self.viol_l1(&self.c) <= CONVEXIFY_MAX_VIOL {
                let (rows, vars) = self.convexify_set();
                let normals: Vec<(Vec<usize>, Vec<f64>)> = rows
                    .iter()
                    .map(|&i| {
                        let (a, b) = (self.csr.ptr[i], self.csr.ptr[i + 1]);
                        (
                            self.csr.col[a..b].to_vec(),
                            (a..b).map(|p| self.jac[self.csr.src[p]]).collect(),
                        )
                    })
                    .collect();
                if let Some((rho, used, uvars)) =
                    crate::dense::convexify_blocks(hbuf, n, min_pivot, &normals, &vars)
                {
                    return Ok(Reg::Convex {
                        rho,
                        rows: used.into_iter().map(|r| rows[r]).collect(),
                        vars: uvars,
                        delta: 0.0,
                    });
                }
            }
            // (a floor of 1e-6 or more of the largest diagonal raised true
            // small curvatures too, and the SQP went from 77 / 82 iterations
            // on the bundled scenarios to 574 / 1075)
            let floor = 1e-8 * hmax.max(1.0);
            let (_, added) = crate::dense::modify_eigen(hbuf, n, floor);
            return Ok(Reg::Eigen { added });
        }
        let mut convex = None;
        if self.opts.convexify {
            let (rows, vars) = self.convexify_set();
            if !rows.is_empty() || !vars.is_empty() {
                let mut mm = vec![0.0; n * n];
                for &i in &rows {
                    let (a, b) = (self.csr.ptr[i], self.csr.ptr[i + 1]);
                    for p in a..b {
                        let (cp, vp) = (self.csr.col[p], self.jac[self.csr.src[p]]);
                        for q in a..b {
                            mm[cp * n + self.csr.col[q]] += vp * self.jac[self.csr.src[q]];
                        }
                    }
                }
                for &j in &vars {
                    mm[j * n + j] += 1.0;
                }
                let mmax = (0..n).map(|i| mm[i * n + i]).fold(0.0f64, f64::max);
                if mmax > 0.0 {
                    let scale = hmax.max(1e-8) / mmax;
                    let mut trial = vec![0.0; n * n];
                    for k in -2..=6 {
                        let rho = scale * 10f64.powi(k);
                        for p in 0..n * n {
                            trial[p] = hbuf[p] + rho * mm[p];
                        }
                        if cholesky_ok(&trial, n, 0.0, min_pivot, work) {
                            hbuf.copy_from_slice(&trial);
                            return Ok(Reg::Convex {
                                rho,
                                rows,
                                vars,
                                delta: 0.0,
                            });
                        }
                    }
                    // The reduced Hessian is not positive definite (or the
                    // active set is off): keep a moderate rho, so that the
                    // shift below only has to fix the curvature left in the
                    // null space of the active gradients (what Ipopt's
                    // inertia correction fixes), not the curvature along
                    // directions the active rows pin down anyway.
                    let rho = scale * 100.0;
                    for p in 0..n * n {
                        hbuf[p] += rho * mm[p];
                    }
                    convex = Some((rho, rows, vars));
                }
            }
        }
        let (mut delta, grow) = if self.delta_last == 0.0 {
            (1e-4, 100.0)
        } else {
            ((self.delta_last / 3.0).max(1e-20), 8.0)
        };
        let mut failed = 0.0;
        loop {
            if cholesky_ok(hbuf, n, delta, min_pivot, work) {
                break;
            }
            failed = delta;
            delta *= grow;
            if delta > 1e40 {
                return Err("inertia correction failed (delta > 1e40)".into());
            }
        }
        // Narrow the bracket (failed, delta] geometrically: the factor
        // 8 or 100 of the schedule would otherwise overshoot the smallest
        // working shift by up to that factor (n is small, a dense Cholesky is
        // cheap).
        if failed > 0.0 {
            for _ in 0..4 {
                let mid = (failed * delta).sqrt();
                if cholesky_ok(hbuf, n, mid, min_pivot, work) {
                    delta = mid;
                } else {
                    failed = mid;
                }
            }
        }
        for i in 0..n {
            hbuf[i * n + i] += delta;
        }
        self.delta_last = delta;
        Ok(match convex {
            Some((rho, rows, vars)) => Reg::Convex {
                rho,
                rows,
                vars,
                delta,
            },
            None => Reg::Delta(delta),
        })
    }

    /// The rows and variables whose gradients the convexification adds
    /// (`rho J_A'J_A + rho I_V`): equalities and fixed variables, and sides
    /// with a multiplier. (Adding the weakly active sides too was measured
    /// worse: 8 generated aircraft went from 188 iterations to the limit.)
    fn convexify_set(&self) -> (Vec<usize>, Vec<usize>) {
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let lmax = norm_inf(&self.lambda).max(norm_inf(&self.z)).max(1.0);
        let thresh = 1e-6 * lmax;
        let rows = (0..self.m)
            .filter(|&i| is_eq(gl[i], gu[i]) || self.lambda[i].abs() > thresh)
            .collect();
        let vars = (0..self.n)
            .filter(|&j| xl[j] == xu[j] || self.z[j].abs() > thresh)
            .collect();
        (rows, vars)
    }

    /// The sparse Hessian model for this iteration, positive definite: the
    /// steps of [`Self::exact_hessian`] on the numerical nonzeros of the
    /// Hessian of the Lagrangian (rows without a multiplier add nothing, so
    /// the pattern is block diagonal per aircraft plus the pairs with
    /// active separation rows), each positive-definiteness test a sparse
    /// Cholesky of one symbolic analysis.
    fn exact_hessian_sparse(&mut self) -> Result<(SpSym, Reg), String> {
        let n = self.n;
        let hs = self.nlp.hessian_structure();
        let mut vals = vec![0.0; hs.rows.len()];
        let x = self.x.clone();
        let lambda = self.lambda.clone();
        self.ev.hessian(&x, &lambda, &mut vals);
        if !all_finite(&vals) {
            return Err("Hessian of the Lagrangian is not finite".into());
        }
        let nz = |k: &usize| vals[*k] != 0.0;
        let mut h = SpSym::pattern(
            n,
            (0..vals.len()).filter(nz).map(|k| (hs.rows[k], hs.cols[k])),
        );
        for k in (0..vals.len()).filter(nz) {
            let p = h.find(hs.rows[k], hs.cols[k]).expect("in pattern");
            h.val[p] += vals[k];
        }
        let hmax = h.diag_max();
        // positive definite with every eigenvalue above `min_eig` (the
        // dense path's pivot floor)
        let min_eig = 1e-12 * hmax.max(1.0);
        let pd = |chol: &mut SparseChol, v: &[f64], delta: f64, pat: &SpSym| -> bool {
            let mut t = v.to_vec();
            for j in 0..n {
                t[pat.diag_pos(j)] += delta - min_eig;
            }
            chol.factor(&t)
        };
        let mut chol = SparseChol::analyze(&h)?;
        if pd(&mut chol, &h.val, 0.0, &h) {
            return Ok((h, Reg::None));
        }
        let mut convex = None;
        if self.opts.convexify {
            let (rows, vars) = self.convexify_set();
            if !rows.is_empty() || !vars.is_empty() {
                let csr = &self.csr;
                let mut entries: Vec<(usize, usize)> = Vec::new();
                for c in 0..n {
                    for p in h.col_ptr[c]..h.col_ptr[c + 1] {
                        entries.push((h.row_idx[p], c));
                    }
                }
                for &i in &rows {
                    for p in csr.ptr[i]..csr.ptr[i + 1] {
                        for q in p..csr.ptr[i + 1] {
                            entries.push((csr.col[p], csr.col[q]));
                        }
                    }
                }
                let mut u = SpSym::pattern(n, entries);
                for c in 0..n {
                    for p in h.col_ptr[c]..h.col_ptr[c + 1] {
                        let pos = u.find(h.row_idx[p], c).expect("in pattern");
                        u.val[pos] += h.val[p];
                    }
                }
                let mut mm = vec![0.0; u.nnz()];
                for &i in &rows {
                    for p in csr.ptr[i]..csr.ptr[i + 1] {
                        let vp = self.jac[csr.src[p]];
                        for q in p..csr.ptr[i + 1] {
                            let vq = self.jac[csr.src[q]];
                            let (a, b) = (csr.col[p], csr.col[q]);
                            let f = if p != q && a == b { 2.0 } else { 1.0 };
                            mm[u.find(a, b).expect("in pattern")] += f * vp * vq;
                        }
                    }
                }
                for &j in &vars {
                    mm[u.diag_pos(j)] += 1.0;
                }
                let mmax = (0..n).map(|j| mm[u.diag_pos(j)]).fold(0.0f64, f64::max);
                h = u;
                chol = SparseChol::analyze(&h)?;
                if mmax > 0.0 {
                    let scale = hmax.max(1e-8) / mmax;
                    let mut trial = vec![0.0; h.nnz()];
                    for k in -2..=6 {
                        let rho = scale * 10f64.powi(k);
                        for p in 0..trial.len() {
                            trial[p] = h.val[p] + rho * mm[p];
                        }
                        if pd(&mut chol, &trial, 0.0, &h) {
                            h.val.copy_from_slice(&trial);
                            return Ok((
                                h,
                                Reg::Convex {
                                    rho,
                                    rows,
                                    vars,
                                    delta: 0.0,
                                },
                            ));
                        }
                    }
                    // as in the dense path: keep a moderate rho
                    let rho = scale * 100.0;
                    for p in 0..mm.len() {
                        h.val[p] += rho * mm[p];
                    }
                    convex = Some((rho, rows, vars));
                }
            }
        }
        let (mut delta, grow) = if self.delta_last == 0.0 {
            (1e-4, 100.0)
        } else {
            ((self.delta_last / 3.0).max(1e-20), 8.0)
        };
        let mut failed = 0.0;
        loop {
            if pd(&mut chol, &h.val, delta, &h) {
                break;
            }
            failed = delta;
            delta *= grow;
            if delta > 1e40 {
                return Err("inertia correction failed (delta > 1e40)".into());
            }
        }
        if failed > 0.0 {
            for _ in 0..4 {
                let mid = (failed * delta).sqrt();
                if pd(&mut chol, &h.val, mid, &h) {
                    delta = mid;
                } else {
                    failed = mid;
                }
            }
        }
        h.shift(delta);
        self.delta_last = delta;
        Ok((
            h,
            match convex {
                Some((rho, rows, vars)) => Reg::Convex {
                    rho,
                    rows,
                    vars,
                    delta,
                },
                None => Reg::Delta(delta),
            },
        ))
    }

    /// Rows entering the QP. The sparse path always screens (its row
    /// generation makes the result the full QP's),  with a radius of at
    /// most [`SPARSE_MAX_RADIUS`].
    fn select_rows(&self, sparse: bool) -> Vec<usize> {
        let (gl, gu) = self.nlp.con_bounds();
        let radius = if sparse {
            self.radius.min(SPARSE_MAX_RADIUS)
        } else {
            self.radius
        };
        let screening = self.opts.screening || sparse;
        // Interior-point multipliers of inactive rows are tiny, not zero.
        let lam_thresh = 1e-6 * norm_inf(&self.lambda).max(1.0);
        let mut rows = Vec::new();
        for i in 0..self.m {
            let (lo, hi) = (gl[i], gu[i]);
            if !lo.is_finite() && !hi.is_finite() {
                continue;
            }
            let take = !screening
                || self.lambda[i].abs() > lam_thresh
                || within_reach(&self.csr, &self.jac, i, self.c[i], (lo, hi), radius);
            if take {
                rows.push(i);
            }
        }
        rows
    }

    /// Keep of `rows` those within reach of the elastic QP's step box
    /// `|d|_inf <= radius` ([`within_reach`], with a margin of 1 %):
    /// the others can be neither active nor violated, and leaving them out
    /// changes nothing of the QP's solution but its cost. The rows dropped
    /// are unmarked in `in_qp` (the row generation checks them as usual).
    /// On 32 generated aircraft within reach at N_c = 200 (m = 20, single
    /// solve) the first three elastic QPs went from 57802 / 42304 / 40777
    /// rows and 12.5 / 8.6 / 5.1 s to 32172 / 30304 / 29545 rows and 5.5 /
    /// 5.1 / 4.7 s (one run each), with the same iterates to the printed
    /// digits.
    fn keep_within_box(&self, rows: &mut Vec<usize>, in_qp: &mut [bool], c: &[f64], radius: f64) {
        if !radius.is_finite() {
            return;
        }
        let (gl, gu) = self.nlp.con_bounds();
        rows.retain(|&i| {
            let keep = within_reach(&self.csr, &self.jac, i, c[i], (gl[i], gu[i]), 1.01 * radius);
            in_qp[i] = keep;
            keep
        });
    }

    /// Whether this QP goes to the interior-point method on the dense
    /// path: no active set to start from (the first QP of a cold start),
    /// from [`COLD_IPM_MIN_VARS`] variables on. From the unconstrained
    /// minimum the dual active-set method walks to the solution one row at a
    /// time at `O(n^2)` each: 6400 changes and 25 s on 32 generated
    /// aircraft (N_c = 50), where the block-by-block method fell back to
    /// the dense one. On 8 and 16 aircraft the interior-point start made
    /// the solves slower (other paths), hence the threshold.
    fn cold_ipm_qp(&self) -> bool {
        self.opts.cold_ipm && self.n >= COLD_IPM_MIN_VARS && self.qp_active.is_empty()
    }

    /// The QP by the sparse interior-point method on the sparse pattern of
    /// the dense model `h`, over `rows` plus the omitted rows its step
    /// violates; its active set (the sides with nonzero multipliers) starts
    /// the next dual active-set QP. An error when it fails (the caller goes
    /// on with the dual active-set method, or, when the QP is infeasible,
    /// with the elastic QP); with the number of QPs solved.
    #[allow(clippy::type_complexity)]
    fn solve_cold_qp_ipm(
        &self,
        h: &Model,
        data: &QpData<'_>,
        rows: &mut Vec<usize>,
    ) -> (
        Result<(QpSol, Vec<crate::dual_qp::Con>), DualQpError>,
        usize,
    ) {
        let Model::Dense(hd) = h else {
            return (Err(DualQpError::NotConvex), 0);
        };
        let n = self.n;
        let nz = (0..n).flat_map(|c| (0..=c).map(move |r| (r, c)));
        let mut sp = SpSym::pattern(n, nz.filter(|&(r, c)| hd[r * n + c] != 0.0));
        for c in 0..n {
            for p in sp.col_ptr[c]..sp.col_ptr[c + 1] {
                sp.val[p] = hd[sp.row_idx[p] * n + c];
            }
        }
        let model = Model::Sparse(sp);
        let q = QpData { h: &model, ..*data };
        let (gl, gu) = self.nlp.con_bounds();
        let mut in_qp = vec![false; self.m];
        for &i in rows.iter() {
            in_qp[i] = true;
        }
        let mut solves = 0;
        loop {
            solves += 1;
            let sol = match solve_qp_ipm(&q, rows, self.settings.print_level) {
                Ok(s) => s,
                Err(e) => return (Err(e), solves),
            };
            if self.add_violated(&mut in_qp, gl, gu, data.c, &sol.d) == 0 {
                if self.settings.print_level >= 2 {
                    eprintln!("sqp:   cold QP by the sparse interior-point method");
                }
                let (xl, xu) = self.nlp.var_bounds();
                let active = active_sides(gl, gu, xl, xu, &sol.lambda, &sol.z, 0.0);
                return (Ok((sol, active)), solves);
            }
            rows.clear();
            rows.extend((0..self.m).filter(|&i| in_qp[i]));
        }
    }

    /// Mark the rows outside the QP (`in_qp` false) that the linearized
    /// step `d` violates; their number.
    fn add_violated(
        &self,
        in_qp: &mut [bool],
        gl: &[f64],
        gu: &[f64],
        c: &[f64],
        d: &[f64],
    ) -> usize {
        let mut added = 0;
        for i in 0..self.m {
            if in_qp[i] || (!gl[i].is_finite() && !gu[i].is_finite()) {
                continue;
            }
            let v = c[i] + self.csr.row_dot(i, &self.jac, d);
            let tol = 1e-12 * (1.0 + v.abs());
            if row_viol(v, gl[i], gu[i]) > tol {
                in_qp[i] = true;
                added += 1;
            }
        }
        if added > 0 && self.settings.print_level >= 2 {
            eprintln!("sqp:   screening: {added} omitted rows violated by the step, re-solving");
        }
        added
    }

    /// Solve the QP over `rows`, adding omitted rows violated by the
    /// linearized step until none is (then the step solves the full QP).
    /// `try_plain`: try the plain QP (no elastic slacks) first; the
    /// steering QPs of an iterate whose plain QP was inconsistent skip it
    /// (it does not depend on the penalty).
    fn solve_qp_generated(
        &mut self,
        h: &Model,
        c: &[f64],
        rows: &mut Vec<usize>,
        nu: f64,
        try_plain: bool,
    ) -> Result<QpSol, String> {
        // (no QP past the time limit: each of the steering QPs would take
        // at least one factorization; the loop then stops at the limit)
        if self.elapsed() > self.settings.time_limit_s {
            return Err("time limit reached".into());
        }
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let data = QpData {
            n: self.n,
            h,
            grad: &self.grad,
            c,
            jac: &self.jac,
            csr: &self.csr,
            gl,
            gu,
            x: &self.x,
            xl,
            xu,
            radius: self.tr_radius,
            time_left: (self.settings.time_limit_s - self.elapsed()).max(1e-3),
        };
        let sparse = matches!(h, Model::Sparse(_));
        let mut plain = self.opts.dual_qp && try_plain;
        if plain && !sparse && self.cold_ipm_qp() {
            let (sol, solves) = self.solve_cold_qp_ipm(h, &data, rows);
            self.qp_solves += solves;
            match sol {
                Ok((sol, active)) => {
                    self.qp_active = active;
                    return Ok(sol);
                }
                // (the dual active-set method would only say so again: on
                // 32 generated aircraft with every separation row, after
                // more than 30 s)
                Err(DualQpError::Infeasible) => plain = false,
                Err(_) => {}
            }
        }
        if plain && (!sparse || self.exact_tail) {
            self.qp_solves += 1;
            let pl = self.settings.print_level;
            // (the eigenvalue-modified Hessian leaves flat directions
            // nearly free, and a cold start from the unconstrained minimum
            // made 1300 active-set changes per QP on scenario 2; from the
            // last QP's active set the pipeline took 0.71 s instead of 1.44)
            let warm = &self.qp_active[..];
            let blocks = self.opts.qp_blocks;
            let lam = &self.lambda[..];
            let sol = match (h, &self.tail_dense) {
                (Model::Sparse(_), Some(dense)) => {
                    solve_qp_dual(&QpData { h: dense, ..data }, self.m, pl, warm, blocks, lam)
                }
                _ => solve_qp_dual(&data, self.m, pl, warm, blocks, lam),
            };
            if let Some((sol, active)) = sol {
                self.qp_active = active;
                return Ok(sol);
            }
        }
        let mut in_qp = vec![false; self.m];
        for &i in rows.iter() {
            in_qp[i] = true;
        }
        let mut ipm = plain && sparse;
        let mut trimmed = false;
        loop {
            self.qp_solves += 1;
            let sol = if ipm {
                match solve_qp_ipm(&data, rows, self.settings.print_level) {
                    Ok(s) => s,
                    Err(_) => {
                        ipm = false;
                        continue;
                    }
                }
            } else {
                // (the elastic QP's step within its own bound: see
                // `Options::elastic_radius`)
                let elastic = QpData {
                    radius: data.radius.min(self.opts.elastic_radius),
                    ..data
                };
                if !trimmed {
                    // (once: a row the step violates is added back for good)
                    self.keep_within_box(rows, &mut in_qp, c, elastic.radius);
                    trimmed = true;
                }
                solve_qp(&elastic, rows, nu, self.m, self.qp_accept_inaccurate)?
            };
            if self.add_violated(&mut in_qp, gl, gu, c, &sol.d) == 0 {
                return Ok(sol);
            }
            rows.clear();
            rows.extend((0..self.m).filter(|&i| in_qp[i]));
        }
    }

    /// The SQP loop, phase by phase: convergence and limits, the Hessian
    /// model, the QP with penalty steering, the line search (filter or l1
    /// merit, second-order corrections), the step.
    fn run(mut self) -> Result<Outcome, SolverError> {
        if !self.start_point() {
            return self.finish(
                Status::EvaluationError,
                0,
                "non-finite function or derivative values at the starting point".into(),
            );
        }
        let n = self.n;
        let m = self.m;
        let tol_feas = self.settings.feasibility_tol;
        let bfgs = self.settings.hessian == HessianMode::DampedBfgs;
        let sparse = self.sparse_linalg(bfgs);
        // Dense n x n buffers only where used.
        let mut quasi = Bfgs::identity(if bfgs { n } else { 0 });
        let mut hbuf = Model::default();
        let mut work = Cholesky::new(if sparse { 0 } else { n });
        let mut infeas_count = 0usize;
        let mut tiny_count = 0usize;
        let mut ls_fail_count = 0usize;
        let mut qp_retry = 0usize;
        let mut iter = 0usize;

        loop {
            // Convergence with the current multipliers (measured by `record`
            // when the iterate has not changed since), and the limits.
            let k = match self.kkt_cache.take() {
                Some(k) => k,
                None => self.kkt(&self.lambda, &self.z),
            };
            if self.converged(&k) {
                return self.finish(Status::Converged, iter, "KKT conditions satisfied".into());
            }
            self.enter_exact_tail(sparse, &k);
            if iter >= self.settings.max_iterations {
                return self.finish(
                    Status::IterationLimit,
                    iter,
                    "iteration limit reached".into(),
                );
            }
            if self.elapsed() > self.settings.time_limit_s {
                return self.finish(Status::TimeLimit, iter, "time limit reached".into());
            }

            // Hessian model.
            let reg = if bfgs {
                hbuf = Model::Dense(quasi.b.clone());
                Reg::None
            } else {
                match self.hessian_model(sparse, &mut hbuf, &mut work, qp_retry) {
                    Ok(r) => r,
                    Err(e) => return self.finish(Status::EvaluationError, iter, e),
                }
            };
            self.tail_dense = match &hbuf {
                Model::Sparse(hs) if self.exact_tail => Some(Model::Dense(hs.to_dense())),
                _ => None,
            };

            // QP with penalty steering (a feasibility step's with the
            // gradient of `stationary_gradient` in place of the objective's).
            let feasibility_step = !bfgs && self.feasibility_step(&k);
            let viol0 = self.viol_l1(&self.c);
            let rows = self.select_rows(sparse);
            let h = std::mem::take(&mut hbuf);
            let grad = if feasibility_step {
                let g = self.stationary_gradient();
                Some(std::mem::replace(&mut self.grad, g))
            } else {
                None
            };
            let qp_result = self.steered_qp(&h, rows, viol0, infeas_count);
            if let Some(g) = grad {
                self.grad = g;
            }
            hbuf = h;
            let (mut sol, rows) = match qp_result {
                Ok((sol, rows, count)) => {
                    infeas_count = count;
                    qp_retry = 0;
                    self.qp_accept_inaccurate = false;
                    (sol, rows)
                }
                Err(e) => {
                    if !bfgs && qp_retry < 3 {
                        // Retry with a stronger (better conditioned) Hessian model.
                        qp_retry += 1;
                        self.qp_accept_inaccurate = qp_retry == 3;
                        if self.settings.print_level >= 2 {
                            eprintln!("sqp:   QP failed ({e}); retrying with H + delta I");
                        }
                        continue;
                    }
                    if bfgs && !quasi.fresh {
                        // Reset the quasi-Newton matrix once and retry.
                        quasi.reset();
                        continue;
                    }
                    return self.finish(
                        Status::Stalled,
                        iter,
                        format!("QP subproblem failed: {e}"),
                    );
                }
            };
            if feasibility_step {
                sol.gd = self.grad.iter().zip(&sol.d).map(|(a, b)| a * b).sum();
                if self.settings.print_level >= 2 {
                    eprintln!(
                        "sqp:   feasibility step: stationary within tolerance (scaled {:.3e}), violation {:.3e}",
                        k.stat_scaled, k.viol
                    );
                }
            }
            self.unshift_multipliers(&reg, &mut sol);
            self.nu = self
                .nu
                .max((1.1 * norm_inf(&sol.lambda)).min(self.opts.penalty_max));

            // Convergence with the QP multipliers at the current point.
            let kq = self.kkt(&sol.lambda, &sol.z);
            if self.settings.print_level >= 2 {
                self.print_qp_kkt(&kq, &sol);
            }
            if self.converged(&kq) {
                self.lambda = sol.lambda;
                self.z = sol.z;
                return self.finish(Status::Converged, iter, "KKT conditions satisfied".into());
            }
            if kq.viol > tol_feas && infeas_count >= 3 {
                self.lambda = sol.lambda;
                self.z = sol.z;
                return self.finish(
                    Status::LocallyInfeasible,
                    iter,
                    format!(
                        "the linearized constraint violation cannot be reduced (violation {:.3e}, l1 {:.3e})",
                        kq.viol, viol0
                    ),
                );
            }

            // Line search, and the derivatives at the accepted point.
            let ls = self.line_search(&sol, &rows, viol0, &mut hbuf);
            let Some(acc) = ls.accepted else {
                if ls.nonfinite_seen {
                    self.lambda = sol.lambda;
                    self.z = sol.z;
                    return self.finish(
                        Status::EvaluationError,
                        iter,
                        "backtracking could not reach a point with finite function values".into(),
                    );
                }
                ls_fail_count += 1;
                if bfgs && !quasi.fresh {
                    quasi.reset();
                    continue;
                }
                if kq.viol > tol_feas && (self.nu >= self.opts.penalty_max || infeas_count > 0) {
                    self.lambda = sol.lambda;
                    self.z = sol.z;
                    return self.finish(
                        Status::LocallyInfeasible,
                        iter,
                        format!(
                            "line search failed at a point with violation {:.3e}",
                            kq.viol
                        ),
                    );
                }
                if kq.viol > tol_feas && self.nu < self.opts.penalty_max && ls_fail_count < 3 {
                    self.nu = (self.nu * 10.0).min(self.opts.penalty_max);
                    continue;
                }
                return self.finish(
                    Status::Stalled,
                    iter,
                    format!(
                        "line search failed (|d| = {:.3e}, merit slope {:.3e}, violation {:.3e}, stationarity {:.3e})",
                        ls.dnorm, ls.dphi, kq.viol, kq.stat_scaled
                    ),
                );
            };
            ls_fail_count = 0;

            // The step.
            if bfgs {
                self.bfgs_update(&mut quasi, &sol.lambda, &acc);
            }
            let step_norm = (0..n)
                .map(|j| (acc.x[j] - self.x[j]).abs())
                .fold(0.0f64, f64::max);
            if step_norm <= 1e-14 * (1.0 + ls.xnorm) {
                tiny_count += 1;
            } else {
                tiny_count = 0;
            }
            self.update_radii(acc.alpha, ls.dnorm, ls.xnorm);
            self.x = acc.x;
            self.f = acc.f;
            self.c = acc.c;
            self.grad = acc.grad;
            self.jac = acc.jac;
            self.lambda = sol.lambda;
            self.z = sol.z;
            iter += 1;
            if self.settings.print_level >= 2 {
                eprintln!(
                    "sqp:   QP rows {}/{}, {} QP iterations (active-set changes, or interior-point / clarabel iterations), |d| = {:.3e}, lin. violation {:.3e} -> {:.3e}",
                    rows.len(),
                    m,
                    sol.iterations,
                    ls.dnorm,
                    viol0,
                    sol.lin_viol
                );
            }
            self.record(iter, acc.alpha, &reg);
            if tiny_count >= 3 {
                let k = self.kkt(&self.lambda, &self.z);
                if self.converged(&k) {
                    return self.finish(Status::Converged, iter, "KKT conditions satisfied".into());
                }
                return self.finish(
                    Status::Stalled,
                    iter,
                    format!(
                        "three consecutive negligible steps (violation {:.3e}, stationarity {:.3e})",
                        k.viol, k.stat_scaled
                    ),
                );
            }
        }
    }

    /// Phase 0: the functions and derivatives at the starting point and
    /// the filter's bounds; `false` if a value is not finite.
    fn start_point(&mut self) -> bool {
        let x = self.x.clone();
        let (mut f, mut c, mut g, mut j) = (
            0.0,
            vec![0.0; self.m],
            vec![0.0; self.n],
            vec![0.0; self.jac.len()],
        );
        let ok = self.eval_point(&x, &mut f, &mut c, &mut g, &mut j);
        self.f = f;
        self.c = c;
        self.grad = g;
        self.jac = j;
        self.record(0, 0.0, &Reg::None);
        if !ok {
            return false;
        }
        let theta0 = self.viol_l1(&self.c);
        self.theta_max = 1e4 * theta0.max(1.0);
        self.theta_min = 1e-4 * theta0.max(1.0);
        if self.settings.print_level >= 2 {
            eprintln!(
                "sqp: n = {}, m = {}, nnz(J) = {}, nnz(H) = {}",
                self.n,
                self.m,
                self.nlp.jacobian_structure().nnz(),
                self.nlp.hessian_structure().nnz()
            );
        }
        true
    }

    /// Sparse or dense linear algebra (option `linalg`; the quasi-Newton
    /// matrix is dense).
    fn sparse_linalg(&self, bfgs: bool) -> bool {
        let sparse = !bfgs
            && match self.opts.linalg {
                LinAlg::Dense => false,
                LinAlg::Sparse => true,
                LinAlg::Auto => self.n >= SPARSE_AUTO_N,
            };
        if self.settings.print_level >= 2 {
            eprintln!(
                "sqp: {} linear algebra",
                if sparse { "sparse" } else { "dense" }
            );
        }
        sparse
    }

    /// The objective's gradient less the stationarity residual at the
    /// current multipliers, `g - (g + J'lambda + z) = -(J'lambda + z)`: a
    /// QP with it has the current multipliers as its own at `d = 0` when
    /// the point is feasible, so its active set is the last QP's and the
    /// dual active-set method starts where it ends.
    fn stationary_gradient(&self) -> Vec<f64> {
        let mut r = self.jt_times(&self.lambda);
        for (rj, zj) in r.iter_mut().zip(&self.z) {
            *rj = -(*rj + zj);
        }
        r
    }

    /// Whether this iteration takes a feasibility step (option
    /// `feasibility_steps`): the QP with the gradient of
    /// [`Self::stationary_gradient`] instead of the objective's, whose step
    /// corrects the violation and leaves out what the stationarity
    /// residual would gain. At an iterate that is stationary and
    /// complementary within the tolerances but not feasible (violation at
    /// most [`FEASIBILITY_STEP_MAX_VIOL`]), the objective's part of an SQP
    /// step can only gain what the optimality tolerance calls nothing,
    /// while it moves along the constraints' curvature and keeps the
    /// violation up. On 32 generated aircraft (N_c = 25, pairs within
    /// reach) the iterates were stationary within 1e-6 from iteration 87
    /// on, and the violation stayed at 1e-4 - 2e-4 for 150 more
    /// iterations: steps of 0.05 along a nearly flat valley (one
    /// aircraft's whole path rising by about 100 m per 100 iterations).
    /// (With the gradient zero instead, the QP started far from the last
    /// active set: 100 000 - 136 000 active-set changes per feasibility
    /// step on 16 aircraft.)
    fn feasibility_step(&self, k: &Kkt) -> bool {
        let tol = self.settings.optimality_tol;
        self.opts.feasibility_steps
            && k.viol > self.settings.feasibility_tol
            && k.viol <= FEASIBILITY_STEP_MAX_VIOL
            && k.stat_scaled <= tol
            && k.compl <= tol * k.s_d
    }

    /// The sparse path's exact tail starts at the first nearly feasible,
    /// nearly stationary iterate.
    fn enter_exact_tail(&mut self, sparse: bool, k: &Kkt) {
        if sparse
            && self.opts.dual_qp
            && !self.exact_tail
            && k.viol <= TAIL_VIOL
            && k.stat_scaled <= TAIL_STAT
        {
            self.exact_tail = true;
            if self.settings.print_level >= 2 {
                eprintln!("sqp:   exact tail: the dual active-set QP from here on");
            }
        }
    }

    /// The exact Hessian model of this iteration (sparse or dense, made
    /// positive definite), shifted further after `qp_retry` failed QPs.
    fn hessian_model(
        &mut self,
        sparse: bool,
        hbuf: &mut Model,
        work: &mut Cholesky,
        qp_retry: usize,
    ) -> Result<Reg, String> {
        let (model, r) = if sparse {
            self.exact_hessian_sparse()
                .map(|(h, r)| (Model::Sparse(h), r))?
        } else {
            let mut hd = match std::mem::take(hbuf) {
                Model::Dense(v) => v,
                Model::Sparse(_) => Vec::new(),
            };
            let r = self.exact_hessian(&mut hd, work)?;
            (Model::Dense(hd), r)
        };
        *hbuf = model;
        if qp_retry > 0 {
            let hmax = hbuf.diag_max(self.n);
            let delta = 1e-4 * hmax.max(1.0) * 100f64.powi(qp_retry as i32 - 1);
            hbuf.shift(self.n, delta);
        }
        Ok(r)
    }

    /// The QP with penalty steering: if the linearization cannot be met,
    /// a feasibility-biased QP (large penalty) says how much violation
    /// can be removed, and the penalty rises until the step removes a
    /// tenth of it. Returns the step, its rows and the new count of
    /// candidate infeasible stationary points (`infeas_count` unchanged
    /// when a steering QP fails).
    fn steered_qp(
        &mut self,
        h: &Model,
        mut rows: Vec<usize>,
        viol0: f64,
        infeas_count: usize,
    ) -> Result<(QpSol, Vec<usize>, usize), String> {
        let lin_tol = 1e-2 * self.settings.feasibility_tol;
        let c0 = self.c.clone();
        let mut sol = self.solve_qp_generated(h, &c0, &mut rows, self.nu, true)?;
        if sol.lin_viol <= lin_tol {
            return Ok((sol, rows, 0));
        }
        // The plain QP does not depend on the penalty: when it was
        // inconsistent here, the steering QPs go to the elastic QP directly.
        let plain = !sol.elastic;
        let nu_inf = (self.nu * 1e4)
            .max(1e6)
            .min(self.opts.penalty_max.max(self.nu) * 100.0);
        let mut rows_inf = rows.clone();
        // The steering QPs only refine the step: if one fails (clarabel
        // can struggle with the very large slack weights), keep the step
        // we have.
        let Ok(sol_inf) = self.solve_qp_generated(h, &c0, &mut rows_inf, nu_inf, plain) else {
            return Ok((sol, rows, infeas_count));
        };
        let dec_inf = (viol0 - sol_inf.lin_viol).max(0.0);
        // Inconsistent linearization and no first-order decrease of the
        // violation possible: a candidate infeasible stationary point.
        let candidate = sol_inf.lin_viol > lin_tol && dec_inf <= 1e-8 * viol0.max(1.0);
        let consistent = sol_inf.lin_viol <= lin_tol;
        let mut tries = 0;
        loop {
            let dec = viol0 - sol.lin_viol;
            let good = if consistent {
                sol.lin_viol <= lin_tol
            } else {
                dec >= 0.1 * dec_inf - 1e-12 * viol0.max(1.0)
            };
            if good {
                break;
            }
            if tries >= 4 || self.nu >= self.opts.penalty_max {
                if !consistent || sol_inf.lin_viol < sol.lin_viol {
                    // Fall back on the feasibility-biased step.
                    self.nu = self.nu.max(nu_inf.min(self.opts.penalty_max));
                    let mut rows_f = rows_inf.clone();
                    if let Ok(sf) = self.solve_qp_generated(h, &c0, &mut rows_f, self.nu, plain) {
                        sol = sf;
                        rows = rows_f;
                    }
                }
                break;
            }
            tries += 1;
            self.nu = (self.nu * 10.0).min(self.opts.penalty_max);
            let mut rows_t = rows.clone();
            match self.solve_qp_generated(h, &c0, &mut rows_t, self.nu, plain) {
                Ok(st) => {
                    sol = st;
                    rows = rows_t;
                }
                Err(_) => break,
            }
        }
        Ok((sol, rows, if candidate { infeas_count + 1 } else { 0 }))
    }

    /// Undo the shift of the multipliers caused by the added `rho J_A'J_A`
    /// term: `lambda_i += rho J_i d`, `z_j += rho d_j`, for the rows and
    /// bounds active at the QP solution only (on the active face the added
    /// term is constant).
    fn unshift_multipliers(&self, reg: &Reg, sol: &mut QpSol) {
        let Reg::Convex {
            rho,
            rows: crow,
            vars: cvar,
            ..
        } = reg
        else {
            return;
        };
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let near = |v: f64, b: f64| b.is_finite() && (v - b).abs() <= 1e-8 * (1.0 + b.abs());
        for &i in crow {
            let jd = self.csr.row_dot(i, &self.jac, &sol.d);
            let v = self.c[i] + jd;
            if near(v, gl[i]) || near(v, gu[i]) {
                sol.lambda[i] += rho * jd;
            }
        }
        for &j in cvar {
            let v = self.x[j] + sol.d[j];
            if near(v, xl[j]) || near(v, xu[j]) {
                sol.z[j] += rho * sol.d[j];
            }
        }
    }

    /// `print_level >= 2`: the KKT measures with the QP's multipliers and
    /// the row of worst complementarity.
    fn print_qp_kkt(&self, kq: &Kkt, sol: &QpSol) {
        eprintln!(
            "sqp:   KKT with QP multipliers: viol {:.2e}, stationarity {:.2e} (scaled {:.2e}), complementarity {:.2e}, s_d {:.2e}, box {:.2e}",
            kq.viol, kq.stat, kq.stat_scaled, kq.compl, kq.s_d, self.tr_radius
        );
        let (gl, gu) = self.nlp.con_bounds();
        let mut w = (0, 0.0);
        for i in 0..self.m {
            let gap = if sol.lambda[i] > 0.0 {
                gu[i] - self.c[i]
            } else {
                self.c[i] - gl[i]
            };
            let v = sol.lambda[i].abs() * if gap.is_finite() { gap.abs() } else { 1.0 };
            if v > w.1 {
                w = (i, v);
            }
        }
        let i = w.0;
        eprintln!(
            "sqp:   worst complementarity row {} ({}): lambda {:.3e}, g {:.6e} in [{:.3e}, {:.3e}], J d {:.3e}, prev lambda {:.3e}",
            i, self.nlp.con_name(i), sol.lambda[i], self.c[i], gl[i], gu[i],
            self.csr.row_dot(i, &self.jac, &sol.d), self.lambda[i]
        );
    }

    /// Line search along the QP step: filter (Waechter-Biegler) or l1
    /// merit, with second-order corrections; the l1 merit test is the
    /// fallback when the filter search fails. Then the derivatives at the
    /// accepted point (backtracking further if they are non-finite) and
    /// the filter's new entry.
    fn line_search(&mut self, sol: &QpSol, rows: &[usize], viol0: f64, hbuf: &mut Model) -> Search {
        let n = self.n;
        let m = self.m;
        let d = sol.d.clone();
        let dnorm = norm_inf(&d);
        let xnorm = norm_inf(&self.x);
        let phi0 = self.f + self.nu * viol0;
        let mut dphi = sol.gd + self.nu * (sol.lin_viol - viol0);
        if dphi >= 0.0 || dphi.is_nan() {
            dphi = -0.5 * sol.dhd.max(0.0);
        }
        let tiny = dnorm <= 1e-14 * (1.0 + xnorm);
        let mut accepted: Option<Trial> = None;
        let mut nonfinite_seen = false;
        let modes: &[LsMode] = if self.opts.filter {
            &[LsMode::Filter, LsMode::Merit]
        } else {
            &[LsMode::Merit]
        };
        let mut used_test = None;
        for &mode in modes {
            let test = LsTest {
                mode,
                f0: self.f,
                th0: viol0,
                gd: sol.gd,
                phi0,
                dphi,
                nu: self.nu,
                theta_max: self.theta_max,
                theta_min: self.theta_min,
                tiny,
            };
            let mut xt = vec![0.0; n];
            let mut ct = vec![0.0; m];
            let mut alpha = 1.0;
            let mut first = true;
            while alpha >= 1e-12 {
                for j in 0..n {
                    xt[j] = self.x[j] + alpha * d[j];
                }
                let ft = self.ev.objective(&xt);
                self.ev.constraints(&xt, &mut ct);
                if !ft.is_finite() || !all_finite(&ct) {
                    nonfinite_seen = true;
                    alpha *= 0.5;
                    first = false;
                    continue;
                }
                let vt = self.viol_l1(&ct);
                if self.settings.print_level >= 3 {
                    self.print_trial(mode, alpha, ft, &ct, vt, phi0, dphi);
                }
                if test.accepts(&self.filter, ft, vt, alpha) {
                    accepted = Some((xt.clone(), ft, ct.clone(), alpha, false));
                    break;
                }
                if first && self.opts.soc && vt >= viol0 && vt > 0.0 {
                    accepted = self.second_order_corrections(&test, sol, rows, &ct, vt, hbuf);
                    if accepted.is_some() {
                        break;
                    }
                }
                first = false;
                alpha *= 0.5;
            }
            if accepted.is_some() {
                used_test = Some(test);
                break;
            }
        }
        // Accept: evaluate derivatives (backtrack further if they are non-finite).
        let mut new_point = None;
        if let (Some((mut xa, mut fa, mut ca, mut aa, _)), Some(test)) = (accepted, &used_test) {
            loop {
                let mut ga = vec![0.0; n];
                let mut ja = vec![0.0; self.jac.len()];
                self.ev.gradient(&xa, &mut ga);
                self.ev.jacobian(&xa, &mut ja);
                if all_finite(&ga) && all_finite(&ja) {
                    new_point = Some(Accepted {
                        x: xa,
                        f: fa,
                        c: ca,
                        grad: ga,
                        jac: ja,
                        alpha: aa,
                    });
                    break;
                }
                nonfinite_seen = true;
                // Backtrack along d from the current point.
                aa *= 0.5;
                let mut found = false;
                while aa >= 1e-12 {
                    xa = (0..n).map(|j| self.x[j] + aa * d[j]).collect();
                    fa = self.ev.objective(&xa);
                    self.ev.constraints(&xa, &mut ca);
                    if fa.is_finite()
                        && all_finite(&ca)
                        && test.accepts(&self.filter, fa, self.viol_l1(&ca), aa)
                    {
                        found = true;
                        break;
                    }
                    aa *= 0.5;
                }
                if !found {
                    break;
                }
            }
        }
        if let (Some(a), Some(test)) = (&new_point, &used_test) {
            if test.augments_filter(a.f, a.alpha) {
                self.filter
                    .push(((1.0 - GAMMA_THETA) * viol0, self.f - GAMMA_F * viol0));
            }
        }
        Search {
            accepted: new_point,
            nonfinite_seen,
            dnorm,
            dphi,
            xnorm,
        }
    }

    /// Second-order corrections (up to [`MAX_SOC`], as Ipopt) of the full
    /// step that `test` rejected at `(ct, vt)`: re-linearize the rows at
    /// the last trial point, `c_soc = c(x + d_k) - J d_k`, and solve the QP
    /// again.
    fn second_order_corrections(
        &mut self,
        test: &LsTest,
        sol: &QpSol,
        rows: &[usize],
        ct: &[f64],
        vt: f64,
        hbuf: &mut Model,
    ) -> Option<Trial> {
        let (n, m) = (self.n, self.m);
        let d = &sol.d;
        let mut d_k = d.clone();
        let mut c_k = ct.to_vec();
        let mut viol_k = vt;
        for _ in 0..MAX_SOC {
            // (every row: the screened-out ones are checked by the row
            // generation with these constants)
            let csoc: Vec<f64> = (0..m)
                .map(|i| c_k[i] - self.csr.row_dot(i, &self.jac, &d_k))
                .collect();
            let mut rows_soc = rows.to_vec();
            let h = std::mem::take(hbuf);
            let soc = self.solve_qp_generated(&h, &csoc, &mut rows_soc, self.nu, true);
            *hbuf = h;
            let Ok(soc) = soc else { break };
            let xs: Vec<f64> = (0..n).map(|j| self.x[j] + soc.d[j]).collect();
            let fs = self.ev.objective(&xs);
            let mut cs = vec![0.0; m];
            self.ev.constraints(&xs, &mut cs);
            if !fs.is_finite() || !all_finite(&cs) {
                break;
            }
            let vs = self.viol_l1(&cs);
            if self.settings.print_level >= 3 {
                eprintln!(
                    "sqp:     SOC: |d_soc - d| = {:.3e}: f {fs:.10e} viol {vs:.3e} merit {:.10e}",
                    (0..n)
                        .map(|j| (soc.d[j] - d[j]).abs())
                        .fold(0.0f64, f64::max),
                    fs + self.nu * vs
                );
            }
            if test.accepts(&self.filter, fs, vs, 1.0) {
                if self.settings.print_level >= 2 {
                    eprintln!("sqp:   second-order correction accepted");
                }
                return Some((xs, fs, cs, 1.0, true));
            }
            if vs > 0.99 * viol_k {
                break;
            }
            viol_k = vs;
            d_k = soc.d;
            c_k = cs;
        }
        None
    }

    /// `print_level >= 3`: one trial point of the line search.
    #[allow(clippy::too_many_arguments)]
    fn print_trial(
        &self,
        mode: LsMode,
        alpha: f64,
        ft: f64,
        ct: &[f64],
        vt: f64,
        phi0: f64,
        dphi: f64,
    ) {
        let (gl, gu) = self.nlp.con_bounds();
        let (mut worst, mut wv) = (0, 0.0);
        let mut nviol = 0;
        for i in 0..self.m {
            let v = row_viol(ct[i], gl[i], gu[i]);
            if v > 0.0 {
                nviol += 1;
            }
            if v > wv {
                (worst, wv) = (i, v);
            }
        }
        eprintln!(
            "sqp:     {mode:?} alpha {alpha:.3e}: f {ft:.10e} viol {vt:.3e} merit {:.10e} (phi0 {phi0:.10e}, slope {dphi:.3e}); {nviol} rows violated, worst {} by {wv:.2e}",
            ft + self.nu * vt,
            self.nlp.con_name(worst)
        );
    }

    /// Powell-damped BFGS update with the new multipliers.
    fn bfgs_update(&self, quasi: &mut Bfgs, lambda: &[f64], acc: &Accepted) {
        let n = self.n;
        let js = self.nlp.jacobian_structure();
        let mut jl_old = vec![0.0; n];
        let mut jl_new = vec![0.0; n];
        jt_mul(&js.rows, &js.cols, &self.jac, lambda, &mut jl_old);
        jt_mul(&js.rows, &js.cols, &acc.jac, lambda, &mut jl_new);
        let s: Vec<f64> = (0..n).map(|j| acc.x[j] - self.x[j]).collect();
        let y: Vec<f64> = (0..n)
            .map(|j| acc.grad[j] + jl_new[j] - self.grad[j] - jl_old[j])
            .collect();
        damped_bfgs_update(&mut quasi.b, n, &s, &y, &mut quasi.fresh);
    }

    /// The step-size box and the screening radius after a step of length
    /// `alpha` along `d` (`dnorm = |d|_inf`).
    fn update_radii(&mut self, alpha: f64, dnorm: f64, xnorm: f64) {
        // After a backtracking line search, limit the next QP step to
        // twice the accepted one (weak curvature of the convexified model
        // otherwise yields long steps that are cut back again); widen it
        // after full steps that reach it.
        if alpha < 1.0 {
            self.tr_radius = (2.0 * alpha * dnorm)
                .max(0.25 * self.tr_radius.min(dnorm))
                .max(1e-8 * (1.0 + xnorm));
        } else if dnorm >= 0.5 * self.tr_radius {
            self.tr_radius *= 2.0;
            if self.tr_radius > 1e3 * (1.0 + xnorm) {
                self.tr_radius = f64::INFINITY;
            }
        }
        self.radius = if self.opts.screening {
            (3.0 * dnorm).max(1e-6 * (1.0 + xnorm))
        } else {
            f64::INFINITY
        };
    }
}

/// The dense damped-BFGS matrix (row-major `n x n`) and whether it is the
/// identity it started from.
struct Bfgs {
    n: usize,
    b: Vec<f64>,
    fresh: bool,
}

impl Bfgs {
    fn identity(n: usize) -> Self {
        let mut q = Bfgs {
            n,
            b: vec![0.0; n * n],
            fresh: true,
        };
        q.reset();
        q
    }
    fn reset(&mut self) {
        self.b.fill(0.0);
        for i in 0..self.n {
            self.b[i * self.n + i] = 1.0;
        }
        self.fresh = true;
    }
}

/// A point the line search accepted, with its derivatives.
struct Accepted {
    x: Vec<f64>,
    f: f64,
    c: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    alpha: f64,
}

/// The line search's result.
struct Search {
    accepted: Option<Accepted>,
    /// A trial point had non-finite values.
    nonfinite_seen: bool,
    /// `|d|_inf` of the QP step, `|x|_inf`, the merit slope.
    dnorm: f64,
    xnorm: f64,
    dphi: f64,
}

/// Powell-damped BFGS update of the dense `b` (row-major, `n x n`).
fn damped_bfgs_update(b: &mut [f64], n: usize, s: &[f64], y: &[f64], fresh: &mut bool) {
    let ss: f64 = s.iter().map(|a| a * a).sum();
    if ss == 0.0 || !all_finite(y) {
        return;
    }
    let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
    if *fresh {
        // Scale the initial identity (Shanno-Phua) when curvature is positive.
        let yy: f64 = y.iter().map(|a| a * a).sum();
        if sy > 0.0 && yy > 0.0 {
            let scale = (yy / sy).clamp(1e-6, 1e6);
            for i in 0..n {
                for j in 0..n {
                    b[i * n + j] = if i == j { scale } else { 0.0 };
                }
            }
        }
        *fresh = false;
    }
    let bs: Vec<f64> = (0..n)
        .map(|i| (0..n).map(|j| b[i * n + j] * s[j]).sum())
        .collect();
    let sbs: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
    if sbs <= 0.0 || sbs.is_nan() {
        return;
    }
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r: Vec<f64> = (0..n)
        .map(|i| theta * y[i] + (1.0 - theta) * bs[i])
        .collect();
    let sr: f64 = s.iter().zip(&r).map(|(a, b)| a * b).sum();
    if sr <= 0.0 || sr.is_nan() {
        return;
    }
    for i in 0..n {
        for j in 0..n {
            b[i * n + j] += -bs[i] * bs[j] / sbs + r[i] * r[j] / sr;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_detects_definiteness() {
        let mut work = Cholesky::new(0);
        // [[2, 1], [1, 2]] is positive definite, [[1, 2], [2, 1]] is not.
        assert!(cholesky_ok(&[2.0, 1.0, 1.0, 2.0], 2, 0.0, 1e-12, &mut work));
        assert!(!cholesky_ok(
            &[1.0, 2.0, 2.0, 1.0],
            2,
            0.0,
            1e-12,
            &mut work
        ));
        // Eigenvalues -1 and 3: a shift above 1 makes it definite.
        assert!(!cholesky_ok(
            &[1.0, 2.0, 2.0, 1.0],
            2,
            0.9,
            1e-12,
            &mut work
        ));
        assert!(cholesky_ok(&[1.0, 2.0, 2.0, 1.0], 2, 1.1, 1e-12, &mut work));
        // NaN is never definite.
        assert!(!cholesky_ok(
            &[f64::NAN, 0.0, 0.0, 1.0],
            2,
            0.0,
            1e-12,
            &mut work
        ));
    }

    #[test]
    fn damped_bfgs_stays_positive_definite() {
        let n = 3;
        let mut b = vec![0.0; n * n];
        for i in 0..n {
            b[i * n + i] = 1.0;
        }
        let mut fresh = true;
        let mut work = Cholesky::new(0);
        // Negative curvature pairs are damped, not taken.
        let pairs = [
            ([1.0, 0.0, 0.0], [-2.0, 0.5, 0.0]),
            ([0.0, 1.0, 1.0], [0.1, 3.0, -1.0]),
            ([1.0, -1.0, 0.5], [0.0, 0.0, 0.0]),
            ([0.3, 0.2, -0.7], [1.0, 1.0, -4.0]),
        ];
        for (s, y) in pairs {
            damped_bfgs_update(&mut b, n, &s, &y, &mut fresh);
            assert!(cholesky_ok(&b, n, 0.0, 1e-14, &mut work), "{b:?}");
            for i in 0..n {
                for j in 0..n {
                    assert!((b[i * n + j] - b[j * n + i]).abs() < 1e-12);
                }
            }
        }
        // A pair with positive curvature (y = B s + 0.7 s: no damping)
        // satisfies the secant equation B+ s = y.
        let s = [0.5, 0.1, -0.2];
        let bs0: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| b[i * n + j] * s[j]).sum())
            .collect();
        let y: Vec<f64> = (0..n).map(|i| bs0[i] + 0.7 * s[i]).collect();
        damped_bfgs_update(&mut b, n, &s, &y, &mut fresh);
        let bs: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| b[i * n + j] * s[j]).sum())
            .collect();
        for i in 0..n {
            assert!((bs[i] - y[i]).abs() < 1e-10, "{bs:?} vs {y:?}");
        }
    }

    #[test]
    fn csr_rows_and_violation() {
        // J = [[1, 0, 2], [0, 3, 0]] given column-major in COO.
        let rows = [0, 1, 0];
        let cols = [0, 1, 2];
        let vals = [1.0, 3.0, 2.0];
        let csr = Csr::new(2, &rows, &cols);
        let d = [1.0, 1.0, 1.0];
        assert_eq!(csr.row_dot(0, &vals, &d), 3.0);
        assert_eq!(csr.row_dot(1, &vals, &d), 3.0);
        assert_eq!(csr.row_norm1(0, &vals), 3.0);
        let mut out = [0.0; 3];
        jt_mul(&rows, &cols, &vals, &[1.0, -1.0], &mut out);
        assert_eq!(out, [1.0, -3.0, 2.0]);
        assert_eq!(row_viol(0.5, 1.0, f64::INFINITY), 0.5);
        assert_eq!(row_viol(2.0, f64::NEG_INFINITY, 1.5), 0.5);
        assert_eq!(row_viol(1.2, 1.0, 1.5), 0.0);
        assert_eq!(row_viol(f64::NAN, 1.0, 1.5), f64::INFINITY);
    }

    /// The elastic QP over the rows within reach of its step box is the QP
    /// over every row: the rows left out are far from their bounds.
    #[test]
    fn rows_out_of_reach_do_not_change_the_elastic_step() {
        // min 1/2 |d|^2 - d_0 over |d|_inf <= 1 with (row by row)
        // 0: d_0 + d_1 >= 5 (violated at d = 0: elastic),
        // 1: -100 <= d_0 - d_1 <= 100 (2 x 1 away at most: out of reach),
        // 2: d_1 <= 0.25 (within reach; active at the solution),
        // 3: d_0 + 2 d_1 >= -2.5 (2.5 from its bound, |a|_1 = 3: within).
        let (rows, cols) = ([0, 0, 1, 1, 2, 3, 3], [0, 1, 0, 1, 1, 0, 1]);
        let jac = [1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 2.0];
        let csr = Csr::new(4, &rows, &cols);
        let (gl, gu) = (
            [5.0, -100.0, -f64::INFINITY, -2.5],
            [f64::INFINITY, 100.0, 0.25, f64::INFINITY],
        );
        let c = [0.0; 4];
        let h = Model::Dense(vec![1.0, 0.0, 0.0, 1.0]);
        let inf = [f64::INFINITY; 2];
        let q = QpData {
            n: 2,
            h: &h,
            grad: &[-1.0, 0.0],
            c: &c,
            jac: &jac,
            csr: &csr,
            gl: &gl,
            gu: &gu,
            x: &[0.0; 2],
            xl: &[-f64::INFINITY; 2],
            xu: &inf,
            radius: 1.0,
            time_left: 60.0,
        };
        let reach: Vec<usize> = (0..4)
            .filter(|&i| within_reach(&csr, &jac, i, c[i], (gl[i], gu[i]), 1.01 * q.radius))
            .collect();
        assert_eq!(reach, [0, 2, 3]);
        let all = solve_qp(&q, &[0, 1, 2, 3], 10.0, 4, false).unwrap();
        let trimmed = solve_qp(&q, &reach, 10.0, 4, false).unwrap();
        // the box and row 2 bind: d = (1, 0.25), row 0 stays elastic
        for (a, b) in all.d.iter().zip(&trimmed.d) {
            assert!((a - b).abs() < 1e-7, "{:?} vs {:?}", all.d, trimmed.d);
        }
        assert!(
            (all.d[0] - 1.0).abs() < 1e-6 && (all.d[1] - 0.25).abs() < 1e-6,
            "{:?}",
            all.d
        );
        assert!((all.lambda[2] - trimmed.lambda[2]).abs() < 1e-6);
        assert_eq!(trimmed.lambda[1], 0.0);
        assert!(all.lambda[1].abs() < 1e-7, "{}", all.lambda[1]);
    }
}
