//! Augmented-Lagrangian backend (`alm`): a LANCELOT / ALGENCAN / OpEn style
//! outer loop (multiplier and penalty updates) over a bound-constrained
//! projected Newton inner solver written for it.
//!
//! # Outer loop
//!
//! The rows `l_i <= g_i(x) <= u_i` (equalities have `l_i = u_i`, one-sided
//! rows an infinite bound) enter the Powell–Hestenes–Rockafellar augmented
//! Lagrangian with the slacks eliminated analytically,
//!
//! ```text
//!   psi(x) = f(x) + sum_i [ rho/2 dist(g_i(x) + y_i/rho, [l_i, u_i])^2 - y_i^2/(2 rho) ],
//! ```
//!
//! which is once continuously differentiable with gradient
//! `grad f + J^T yhat`, `yhat_i = rho (s_i - P_[l_i,u_i](s_i))`,
//! `s_i = g_i + y_i/rho` (the first-order multiplier estimate; sign
//! convention of [`Outcome`]: Lagrangian `f + lambda^T g`, a row active at its
//! upper bound has `lambda >= 0`, at its lower bound `lambda <= 0`). Each
//! subproblem minimizes `psi` subject to the variable bounds only (the
//! constant `-y^2/(2 rho)` is left out of the computed value).
//!
//! After each subproblem: `y <- yhat` (safeguarded to `|y| <= 1e12`), the
//! infeasibility-complementarity measure `V = ||g - P(g + y_old/rho)||_inf`
//! (ALGENCAN's) is compared with the previous one and, if it did not drop by
//! the factor 0.25, `rho <- 10 rho` (up to 1e12). The inner tolerance starts at
//! 0.1 and falls by 10 per outer iteration down to `optimality_tol` (at once
//! when there are no rows, with a warm start, or as soon as a subproblem
//! solution meets the feasibility target); it is scaled by the `s_d` of the
//! current multipliers like the outer stationarity test. The initial penalty
//! is `rho = 10`; every subproblem starts from the previous solution.
//!
//! Converged requires all of: the true `max_violation <= 0.1 feasibility_tol`,
//! `V <= 0.1 feasibility_tol` (which also enforces complementarity; see
//! `FEAS_TARGET` for the factor 0.1 and its fallback) and the projected
//! gradient of the Lagrangian at `lambda = yhat`, i.e. the KKT stationarity
//! residual `||grad f + J^T lambda + z||_inf` with the bound multipliers `z`
//! it implies, `<= optimality_tol * s_d` with the SQP backend's (Ipopt's)
//! scaling `s_d = max(100, (||lambda||_1 + ||z||_1) / (m + n)) / 100`.
//!
//! `LocallyInfeasible` is reported when `V > feasibility_tol`, `rho >= 1e8`,
//! `V` stagnates (`V > 0.9 V_prev`) and the point is stationary for the
//! infeasibility itself: `||x - P_box(x - J^T r)||_inf <= 1e-3 ||r||_inf *
//! max(1, ||J||_max)` with `r = g - P_[l,u](g)`. When `rho` reaches its cap
//! without that, the status is `Stalled`.
//!
//! # Inner solver: projected Newton with the exact generalized Hessian
//!
//! `psi` is piecewise twice differentiable; its generalized Hessian is
//! `H = H_L(x, yhat) + rho sum_{i active} grad g_i grad g_i^T` (the
//! Hessian of the Lagrangian from [`Nlp::hessian_values`] with `sigma = 1`,
//! `lambda = yhat`, plus the Gauss–Newton terms of the rows whose shifted
//! value `s_i` lies outside its interval; equality rows always). `H` is
//! sparse ([`crate::sparse::SpSym`], upper triangle): its pattern is that of
//! `H_L` plus the clique of every row (any row can become active) plus the
//! diagonal, built once per solve (the cliques once per distinct column set
//! of the rows), with one symbolic analysis (AMD ordering) per solve; every
//! factorization re-assembles the values on that pattern and runs faer's
//! sequential sparse Cholesky ([`crate::sparse::SparseChol`]). Each inner
//! iteration (Bertsekas' projected Newton method):
//!
//! 1. `eps = min(1e-3, ||x - P(x - grad psi)||_inf)`; the active set holds
//!    the variables within `eps` of a bound whose gradient points outward;
//!    they get the diagonally scaled steepest-descent step
//!    `-grad_i / H_ii`.
//! 2. On the free set `F`, `d_F` approximately minimizes the piecewise
//!    quadratic model `q(d) = grad f . d + 1/2 d^T (H_L + tau I) d +
//!    sum_i rho/2 dist(s_i + J_i d, [l_i, u_i])^2` (rows linearized inside
//!    the distance): starting from `d = 0` and the rows active at `x`, each
//!    pass solves the quadratic piece of the current row set by a sparse
//!    Cholesky factorization (its matrix is the generalized Hessian above
//!    with the current row set, the variables outside `F` given identity
//!    rows and columns), moves towards that solution with backtracking on
//!    `q` (so `q` decreases monotonically and cannot cycle; along the
//!    segment `q` is a quadratic plus one distance term per row, whose
//!    linearized values and slopes are computed once per pass, so a trial
//!    costs O(m)) and recomputes
//!    the row set from `s + J d`; at most
//!    `MODEL_PASSES` passes. The first pass is the plain generalized Newton
//!    step; the later ones anticipate the rows the step switches on or off.
//!    Without them Newton's method zig-zagged across the kinks of `psi` on
//!    the trajectory NLPs (the active rows alternating between two sets and
//!    every other step cut to a few percent). By default
//!    (`hessian_modification = eigen`) `H_L` is made positive definite first,
//!    once per inner iteration: each connected block of its nonzeros whose
//!    Cholesky fails gets its eigenvalues below `1e-8` of the largest
//!    diagonal raised to their absolute value ([`crate::dense::modify_eigen`],
//!    as in the SQP backend), so every direction of positive curvature keeps
//!    its exact curvature. For that, the pattern of `H_L` holds every entry
//!    of each connected block of its structure (per aircraft, joined by
//!    pairwise terms; terms declared linear, such as the timing rows, add no
//!    entries); a block of more than `EIGEN_BLOCK_MAX` variables leaves the
//!    shift alone. Measured (2026-12-17, one N_c = 25 solve of the peer's
//!    NLP each, `ctp solve`, against `shift`): scenario 1 668 -> 147 inner
//!    iterations in its first stage, 1.71 -> 0.98 s; scenario 2 8.80 ->
//!    2.00 s (its J 0.5317 -> 0.5326, a neighbouring local optimum).
//!    Then (and with `hessian_modification = shift` alone) `tau >= 0` is the
//!    first shift of Ipopt's inertia-correction schedule (0, then 1e-4 or a
//!    third of the last shift, then x100 / x8) for which the factorization
//!    succeeds (no non-positive pivot); if the model still does not
//!    decrease, the scaled steepest-descent direction is used.
//! 3. Projected Armijo search along the arc `x(a) = P(x + a d)`:
//!    `psi(x(a)) <= psi(x) + 1e-4 grad psi . (x(a) - x)`, halving `a`
//!    (quartering it after non-finite values). Decreases at the rounding
//!    level of `psi` are accepted when the prediction is at that level too
//!    (so Newton can still reduce the gradient at large `rho`). If the
//!    projection destroys descent, the scaled steepest-descent direction on
//!    all variables is searched instead.
//!
//! Stops when the projected gradient is below the inner tolerance. Away from
//! the kinks of `psi` (rows changing between active and inactive) this is
//! Newton's method on a smooth function, so the inner solves converge
//! quadratically once the active rows settle. All buffers (sparse Hessian of
//! the Lagrangian, generalized Hessian pattern and values, symbolic and
//! numeric Cholesky factor, trial point, Jacobian values, ...; nothing
//! `n x n` dense) live in one cache
//! allocated once per solve and reused by every inner iteration.
//!
//! # Reporting
//!
//! `history` has one [`IterRecord`] per **outer** iteration (record 0 is the
//! starting point): objective, true `max_violation`, projected gradient of the
//! Lagrangian, the infinity norm of the outer step `x_k - x_{k-1}` as
//! `step_length`, and the `rho` used in that subproblem as `penalty`.
//! `iterations` counts outer iterations (`Settings::max_iterations` limits
//! them); the message reports the total of inner iterations. Bound
//! multipliers: `z_i = -(grad f + J^T lambda)_i` at an active bound when the
//! sign is right (`z = z_u - z_l`), else 0.
//!
//! `EvaluationError`: the functions are non-finite at the starting point, or
//! their derivatives are non-finite at an accepted point, or a line search
//! ends without an acceptable point after meeting non-finite values.
//!
//! Options (`Settings::options`): `rho_init` (10), `rho_max` (1e12),
//! `rho_factor` (10, > 1), `decrease_factor` (0.25, in (0, 1]),
//! `inner_max_iter` (500), `hessian_modification` (`eigen`, or `shift`);
//! the table is [`crate::options::ALM`], and an
//! unknown key or a bad value is an error listing the known keys.
//!
//! The method is deterministic: no randomness, no threads, no hashing.

// Index loops over several parallel arrays read more clearly here.
#![allow(clippy::needless_range_loop)]

use crate::api::*;
use crate::eval::{all_finite, norm_inf, Evaluator};
use crate::sparse::{SpSym, SparseChol};
use ctp_autodiff::Nlp;
use std::time::Instant;

/// The outer loop aims at `FEAS_TARGET * feasibility_tol` for the violation
/// and `V`: the objective error of an ALM iterate is about `|lambda| *
/// violation`, and the multiplier iteration converges only linearly, so
/// stopping right at the tolerance leaves the objective visibly inexact. If
/// the loop ends (iteration limit, stall) at an iterate that meets the
/// tolerances themselves, it still reports `Converged`.
const FEAS_TARGET: f64 = 0.1;

/// Most active-set passes of the step model in [`Cache::newton_dir`].
const MODEL_PASSES: usize = 15;

/// Largest connected block of the Hessian of the Lagrangian for the
/// eigenvalue modification (its dense eigendecomposition costs about
/// `9 k^3`); a larger block leaves the shift `tau I` alone. Measured
/// 2026-12-17 on 8 generated aircraft (one N_c = 100 solve of the peer
/// NLP, one block of 488 variables): 400 (shift) stopped at the 60 s limit,
/// 1000 (eigen) converged in 17.4 s, 7 outer iterations, the SQP's J. On 16
/// aircraft at N_c = 25 (976 variables) both stopped at a 150 s limit,
/// after 4 (eigen) and 5 (shift) outer iterations.
const EIGEN_BLOCK_MAX: usize = 1000;

/// The augmented-Lagrangian backend.
pub struct Alm;

/// Tunable constants (defaults documented in the module docs).
#[derive(Clone, Debug, PartialEq)]
struct Params {
    rho_init: f64,
    rho_max: f64,
    rho_factor: f64,
    decrease_factor: f64,
    inner_max_iter: usize,
    /// `hessian_modification = eigen` (else `shift`).
    eigen: bool,
}

/// The defaults: the only copy (the option table's default column is tested
/// against it).
impl Default for Params {
    fn default() -> Self {
        Params {
            rho_init: 10.0,
            rho_max: 1e12,
            rho_factor: 10.0,
            decrease_factor: 0.25,
            inner_max_iter: 500,
            eigen: true,
        }
    }
}

impl Params {
    fn from_settings(s: &Settings) -> Result<Self, SolverError> {
        let mut p = Params::default();
        for (spec, v) in crate::options::parse("alm", &s.options)? {
            match spec.name {
                "rho_init" => p.rho_init = v.as_f64(),
                "rho_max" => p.rho_max = v.as_f64(),
                "rho_factor" => p.rho_factor = v.as_f64(),
                "decrease_factor" => p.decrease_factor = v.as_f64(),
                "inner_max_iter" => p.inner_max_iter = v.as_f64() as usize,
                "hessian_modification" => p.eigen = v.as_str() == "eigen",
                other => unreachable!("alm option table and parser disagree on `{other}`"),
            }
        }
        p.inner_max_iter = p.inner_max_iter.max(1);
        Ok(p)
    }
}

/// Why an inner solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Inner {
    Converged,
    IterLimit,
    Stalled,
    EvalError,
    TimeLimit,
    /// A count of the evaluation budget is used up.
    EvalLimit,
}

/// Everything the inner and outer loops need, allocated once per solve.
struct Cache {
    n: usize,
    m: usize,
    xl: Vec<f64>,
    xu: Vec<f64>,
    gl: Vec<f64>,
    gu: Vec<f64>,
    /// Jacobian entries of each row: `(column, index into jac values)`.
    rows: Vec<Vec<(usize, usize)>>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    /// Current point and its data: constraint values, `psi` (without its
    /// constant), objective gradient, `grad psi = grad f + J^T yhat`,
    /// Jacobian values, multiplier estimate `yhat`.
    x: Vec<f64>,
    g: Vec<f64>,
    psi: f64,
    gf: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
    yhat: Vec<f64>,
    /// Trial point and its constraint values.
    xt: Vec<f64>,
    gt: Vec<f64>,
    /// Hessian values as the NLP returns them; the Hessian of the
    /// Lagrangian `H_L` as a [`SpSym`] (its structure plus the diagonal)
    /// and the position in it of each entry of `hv`.
    hv: Vec<f64>,
    hl: SpSym,
    hl_pos: Vec<usize>,
    /// Eigenvalue modification of `H_L` (`hessian_modification = eigen`;
    /// empty when off): the connected blocks of the structure of `H_L`
    /// (whose pattern in `hl` is then every entry of each block, so the
    /// modified matrix fits it), for each block the position in `hl.val` of
    /// each of its `k x k` entries (row-major, both triangles) and one
    /// dense scratch block; eigenvalues raised at the last evaluation and
    /// the most added.
    eig_blocks: Vec<Vec<usize>>,
    eig_pos: Vec<Vec<usize>>,
    eig_a: Vec<f64>,
    eig_count: usize,
    eig_added: f64,
    /// Generalized Hessian `M` of the current pass (pattern: `H_L`, the
    /// clique of every row, the diagonal; non-free variables get an
    /// identity row and column); position in `mm` of each entry of `hl`;
    /// values handed to the factorization (`mm` plus the shift).
    mm: SpSym,
    hl_in_mm: Vec<usize>,
    mv: Vec<f64>,
    /// The rows' distinct column sets (sorted, duplicates merged): each
    /// set's columns, the positions in `mm` of its upper-triangle clique
    /// (`(a, b)` for `a <= b` in the set, row by row), the set of each row
    /// and, for each Jacobian entry of a row (same order as `rows`), the
    /// slot of its column in the set; scratch for one row's merged values.
    set_cols: Vec<Vec<usize>>,
    set_pos: Vec<Vec<u32>>,
    row_set: Vec<usize>,
    row_slot: Vec<Vec<usize>>,
    u: Vec<f64>,
    /// Symbolic analysis of `mm` (once per solve) and the numeric factor.
    chol: SparseChol,
    /// Newton direction; scratch vector.
    d: Vec<f64>,
    w: Vec<f64>,
    free: Vec<usize>,
    is_free: Vec<bool>,
    /// Shifted row values `g + y/rho`; the bound each row is outside of in
    /// the step model (NaN: inside); diagonal of the generalized Hessian;
    /// position of each variable in `free` (`usize::MAX`: not free); model
    /// passes of the last direction.
    sh: Vec<f64>,
    bnd: Vec<f64>,
    /// Trial direction of the step model.
    dn: Vec<f64>,
    /// The step model along one pass's segment `d + t (w - d)`: the
    /// direction `w - d` on the free set, `H_L d` (scratch), and per row
    /// the linearized value at `d` and its slope (so each backtracking
    /// trial costs O(m), not a walk over the rows' nonzeros).
    seg: Vec<f64>,
    hd: Vec<f64>,
    row_at: Vec<f64>,
    row_slope: Vec<f64>,
    diag: Vec<f64>,
    pos: Vec<usize>,
    passes: usize,
    /// Shift of the last successful factorization (Ipopt-style memory).
    tau_last: f64,
    /// Shift used for the current direction.
    tau: f64,
    inner_iters: usize,
    /// Model passes and sparse factorizations over the solve (print level 2).
    passes_total: usize,
    factors: usize,
    /// Print one line per inner iteration (print level 2).
    debug: bool,
    /// Rows in the generalized Hessian at the last inner iteration.
    n_active: usize,
}

fn project(v: f64, lo: f64, hi: f64) -> f64 {
    // Bounds are validated (lo <= hi, not NaN); NaN `v` stays NaN.
    v.max(lo).min(hi)
}

impl Cache {
    fn new(nlp: &dyn Nlp, eigen: bool) -> Result<Self, SolverError> {
        let n = nlp.num_vars();
        let m = nlp.num_cons();
        let (xl, xu) = nlp.var_bounds();
        let (gl, gu) = nlp.con_bounds();
        let js = nlp.jacobian_structure();
        let hs = nlp.hessian_structure();
        let mut rows = vec![Vec::new(); m];
        for k in 0..js.nnz() {
            rows[js.rows[k]].push((js.cols[k], k));
        }
        // H_L on its own pattern, or on the dense blocks of it (eigenvalue
        // modification).
        let hs_entries = || hs.rows.iter().copied().zip(hs.cols.iter().copied());
        let eig_blocks = if eigen {
            crate::dense::connected_blocks(n, hs_entries())
        } else {
            Vec::new()
        };
        let eig_blocks = if eig_blocks.iter().any(|b| b.len() > EIGEN_BLOCK_MAX) {
            Vec::new()
        } else {
            eig_blocks
        };
        let hl = if eig_blocks.is_empty() {
            SpSym::pattern(n, hs_entries())
        } else {
            SpSym::pattern(
                n,
                eig_blocks
                    .iter()
                    .flat_map(|b| b.iter().flat_map(|&r| b.iter().map(move |&c| (r, c))))
                    .filter(|&(r, c)| r <= c),
            )
        };
        let eig_pos: Vec<Vec<usize>> = eig_blocks
            .iter()
            .map(|b| {
                b.iter()
                    .flat_map(|&r| b.iter().map(move |&c| (r, c)))
                    .map(|(r, c)| hl.find(r, c).expect("in pattern"))
                    .collect()
            })
            .collect();
        let kmax = eig_blocks.iter().map(|b| b.len()).max().unwrap_or(0);
        let hl_pos: Vec<usize> = (0..hs.nnz())
            .map(|k| hl.find(hs.rows[k], hs.cols[k]).expect("in pattern"))
            .collect();
        // Distinct column sets of the rows (many rows share one, e.g. the
        // same constraint at several points of one spline span), so the
        // cliques are generated and stored once per set.
        let mut set_of: std::collections::BTreeMap<Vec<usize>, usize> = Default::default();
        let mut set_cols: Vec<Vec<usize>> = Vec::new();
        let mut row_set = vec![0usize; m];
        let mut row_slot = vec![Vec::new(); m];
        for i in 0..m {
            let mut cols: Vec<usize> = rows[i].iter().map(|&(c, _)| c).collect();
            cols.sort_unstable();
            cols.dedup();
            row_slot[i] = rows[i]
                .iter()
                .map(|&(c, _)| cols.binary_search(&c).expect("own column"))
                .collect();
            let next = set_cols.len();
            let id = *set_of.entry(cols.clone()).or_insert(next);
            if id == next {
                set_cols.push(cols);
            }
            row_set[i] = id;
        }
        let mut pat: Vec<(usize, usize)> = (0..n)
            .flat_map(|c| (hl.col_ptr[c]..hl.col_ptr[c + 1]).map(move |p| (p, c)))
            .map(|(p, c)| (hl.row_idx[p], c))
            .collect();
        for cols in &set_cols {
            for (a, &ca) in cols.iter().enumerate() {
                for &cb in &cols[a..] {
                    pat.push((ca, cb));
                }
            }
        }
        let mm = SpSym::pattern(n, pat);
        if mm.nnz() >= u32::MAX as usize {
            return Err(SolverError::Internal {
                backend: "alm",
                reason: format!("generalized Hessian too large ({} entries)", mm.nnz()),
            });
        }
        let hl_in_mm: Vec<usize> = (0..n)
            .flat_map(|c| (hl.col_ptr[c]..hl.col_ptr[c + 1]).map(move |p| (p, c)))
            .map(|(p, c)| mm.find(hl.row_idx[p], c).expect("in pattern"))
            .collect();
        let set_pos: Vec<Vec<u32>> = set_cols
            .iter()
            .map(|cols| {
                let mut v = Vec::with_capacity(cols.len() * (cols.len() + 1) / 2);
                for (a, &ca) in cols.iter().enumerate() {
                    for &cb in &cols[a..] {
                        v.push(mm.find(ca, cb).expect("in pattern") as u32);
                    }
                }
                v
            })
            .collect();
        let umax = set_cols.iter().map(|c| c.len()).max().unwrap_or(0);
        let chol = SparseChol::analyze(&mm).map_err(|reason| SolverError::Internal {
            backend: "alm",
            reason,
        })?;
        let x: Vec<f64> = nlp
            .initial_point()
            .iter()
            .enumerate()
            .map(|(i, &v)| project(v, xl[i], xu[i]))
            .collect();
        Ok(Cache {
            n,
            m,
            xl: xl.to_vec(),
            xu: xu.to_vec(),
            gl: gl.to_vec(),
            gu: gu.to_vec(),
            rows,
            jac_rows: js.rows.clone(),
            jac_cols: js.cols.clone(),
            xt: x.clone(),
            x,
            g: vec![0.0; m],
            psi: f64::NAN,
            gf: vec![0.0; n],
            grad: vec![0.0; n],
            jac: vec![0.0; js.nnz()],
            yhat: vec![0.0; m],
            gt: vec![0.0; m],
            hv: vec![0.0; hs.nnz()],
            hl,
            hl_pos,
            eig_blocks,
            eig_pos,
            eig_a: vec![0.0; kmax * kmax],
            eig_count: 0,
            eig_added: 0.0,
            mv: vec![0.0; mm.nnz()],
            mm,
            hl_in_mm,
            set_cols,
            set_pos,
            row_set,
            row_slot,
            u: vec![0.0; umax],
            chol,
            d: vec![0.0; n],
            w: vec![0.0; n],
            free: Vec::with_capacity(n),
            is_free: vec![true; n],
            sh: vec![0.0; m],
            dn: vec![0.0; n],
            seg: vec![0.0; n],
            hd: vec![0.0; n],
            row_at: vec![0.0; m],
            row_slope: vec![0.0; m],
            bnd: vec![f64::NAN; m],
            diag: vec![0.0; n],
            pos: vec![0; n],
            passes: 0,
            tau_last: 0.0,
            tau: 0.0,
            inner_iters: 0,
            passes_total: 0,
            factors: 0,
            debug: false,
            n_active: 0,
        })
    }

    /// `psi(x) - f(x) + sum_i y_i^2 / (2 rho)`, i.e. the penalty part
    /// `sum_i rho/2 dist(g_i + y_i/rho, [l_i, u_i])^2` (the constant is left
    /// out: it does not change the minimizer and only costs digits).
    fn penalty(&self, g: &[f64], y: &[f64], rho: f64) -> f64 {
        let mut v = 0.0;
        for i in 0..self.m {
            let s = g[i] + y[i] / rho;
            let d = s - project(s, self.gl[i], self.gu[i]);
            v += 0.5 * rho * d * d;
        }
        v
    }

    /// `psi` at the trial point `xt` (constraints into `gt`); NaN if the
    /// functions are not finite there.
    fn trial_psi(&mut self, ev: &mut Evaluator<'_>, y: &[f64], rho: f64) -> f64 {
        let f = ev.objective(&self.xt);
        if !f.is_finite() {
            return f64::NAN;
        }
        ev.constraints(&self.xt, &mut self.gt);
        if !all_finite(&self.gt) {
            return f64::NAN;
        }
        f + self.penalty(&self.gt, y, rho)
    }

    /// `g` and `psi` at the current point. False if non-finite.
    fn eval_point(&mut self, ev: &mut Evaluator<'_>, y: &[f64], rho: f64) -> bool {
        let f = ev.objective(&self.x);
        ev.constraints(&self.x, &mut self.g);
        if !f.is_finite() || !all_finite(&self.g) {
            return false;
        }
        self.psi = f + self.penalty(&self.g, y, rho);
        self.psi.is_finite()
    }

    /// `yhat = rho (s - P(s))` with `s = g + y/rho`, `grad f`, the Jacobian
    /// and `grad psi = grad f + J^T yhat` at the current point (with `g`
    /// current). False if non-finite.
    fn eval_grad(&mut self, ev: &mut Evaluator<'_>, y: &[f64], rho: f64) -> bool {
        for i in 0..self.m {
            let s = self.g[i] + y[i] / rho;
            self.yhat[i] = rho * (s - project(s, self.gl[i], self.gu[i]));
        }
        ev.gradient(&self.x, &mut self.gf);
        ev.jacobian(&self.x, &mut self.jac);
        self.grad.copy_from_slice(&self.gf);
        for k in 0..self.jac.len() {
            self.grad[self.jac_cols[k]] += self.yhat[self.jac_rows[k]] * self.jac[k];
        }
        all_finite(&self.grad) && all_finite(&self.jac)
    }

    /// Sparse Hessian of the Lagrangian `H_L(x, yhat)` into `hl` (needs
    /// `eval_grad` first; repeated structure entries are summed); the
    /// Gauss–Newton terms of the generalized Hessian are added per step in
    /// [`Cache::newton_dir`]. False if non-finite.
    fn eval_hess(&mut self, ev: &mut Evaluator<'_>) -> bool {
        ev.hessian(&self.x, &self.yhat, &mut self.hv);
        self.hl.val.fill(0.0);
        for (k, &p) in self.hl_pos.iter().enumerate() {
            self.hl.val[p] += self.hv[k];
        }
        if !all_finite(&self.hl.val) {
            return false;
        }
        self.modify_eigen();
        true
    }

    /// `hessian_modification = eigen`: every connected block of the
    /// nonzeros of `H_L` (within a block of its structure; e.g. aircraft
    /// whose separation rows carry no multiplier fall apart) whose Cholesky
    /// fails gets its eigenvalues below `1e-8` of the largest diagonal
    /// raised to their absolute value ([`crate::dense::modify_eigen`]), so
    /// the step model is convex and every direction of positive curvature
    /// keeps its exact curvature (a shift `tau I` perturbs them all).
    fn modify_eigen(&mut self) {
        self.eig_count = 0;
        self.eig_added = 0.0;
        if self.eig_blocks.is_empty() {
            return;
        }
        let hmax = self.hl.diag_max();
        let floor = 1e-8 * hmax.max(1.0);
        for (b, pos) in self.eig_pos.iter().enumerate() {
            let k = self.eig_blocks[b].len();
            let a = &mut self.eig_a[..k * k];
            for (e, &p) in pos.iter().enumerate() {
                a[e] = self.hl.val[p];
            }
            let (c, add) = crate::dense::modify_eigen(a, k, floor);
            if c == 0 {
                continue;
            }
            self.eig_count += c;
            self.eig_added = self.eig_added.max(add);
            for (e, &p) in pos.iter().enumerate() {
                self.hl.val[p] = a[e];
            }
        }
    }

    /// The generalized Hessian of the current pass into `mm`: `H_L` plus
    /// `rho J_i' J_i` for the rows with a bound in `bnd`, with an identity
    /// row and column for every non-free variable (no shift yet).
    fn assemble(&mut self, rho: f64) {
        let mm = &mut self.mm;
        mm.val.fill(0.0);
        for (q, &p) in self.hl_in_mm.iter().enumerate() {
            mm.val[p] += self.hl.val[q];
        }
        for i in 0..self.m {
            if self.bnd[i].is_nan() {
                continue;
            }
            let set = self.row_set[i];
            let l = self.set_cols[set].len();
            // The row's values merged per distinct column (a column may
            // appear twice in a row), so the clique of the set is the
            // outer product u u': an off-diagonal upper entry (a < b) stands
            // for both (a, b) and (b, a) and gets u_a u_b once.
            let u = &mut self.u[..l];
            u.fill(0.0);
            for (e, &(_, ka)) in self.rows[i].iter().enumerate() {
                u[self.row_slot[i][e]] += self.jac[ka];
            }
            let pos = &self.set_pos[set];
            let mut e = 0;
            for a in 0..l {
                let va = rho * u[a];
                for b in a..l {
                    mm.val[pos[e] as usize] += va * u[b];
                    e += 1;
                }
            }
        }
        // Non-free variables: identity rows and columns.
        for c in 0..self.n {
            let free_c = self.is_free[c];
            for p in mm.col_ptr[c]..mm.col_ptr[c + 1] {
                let r = mm.row_idx[p];
                if !free_c || !self.is_free[r] {
                    mm.val[p] = if r == c { 1.0 } else { 0.0 };
                }
            }
        }
    }

    /// `||x - P(x - grad)||_inf` for the gradient in `grad` (at a multiplier
    /// estimate `yhat`, the projected gradient of the Lagrangian).
    fn proj_grad(&self) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.n {
            let p = project(self.x[i] - self.grad[i], self.xl[i], self.xu[i]);
            v = v.max((self.x[i] - p).abs());
        }
        v
    }

    /// Projected Newton direction into `d` (Bertsekas): variables within
    /// `eps` of a bound with the gradient pointing outward form the active
    /// set and get the diagonally scaled steepest-descent step. On the free
    /// set `F`, `d_F` minimizes the piecewise-quadratic model
    ///
    /// ```text
    ///   q(d) = grad f . d + 1/2 d^T (H_L + tau I) d + sum_i rho/2 dist(s_i + J_i d, [l_i, u_i])^2
    /// ```
    ///
    /// (`s = g + y/rho`; the rows linearized inside the distance) by a few
    /// passes of an active-set iteration on the rows: with the rows `A` the
    /// model puts outside their interval (each at the bound `b_i` it
    /// crosses), `(H_L + rho J_A^T J_A + tau I) d = -(grad f + rho J_A^T
    /// (s_A - b_A))`; then `A` is recomputed from `s + J d`, until it repeats
    /// (at most [`MODEL_PASSES`] passes). Starting from the rows active at
    /// `x`, the first pass is the plain generalized Newton step; the later
    /// ones anticipate the rows the step switches on or off, which otherwise
    /// makes Newton's method zig-zag across the kinks of `psi`. `tau >= 0` is
    /// the first shift of Ipopt's schedule for which the sparse Cholesky
    /// factorization succeeds. Returns false if no shift up to 1e40 works
    /// (then `d` is the scaled steepest-descent direction).
    fn newton_dir(&mut self, y: &[f64], rho: f64) -> bool {
        let n = self.n;
        let m = self.m;
        let eps = self.proj_grad().min(1e-3);
        // Rows active at x and the diagonal of the generalized Hessian.
        for i in 0..m {
            let s = self.g[i] + y[i] / rho;
            self.sh[i] = s;
            self.bnd[i] = if s < self.gl[i] || self.gl[i] == self.gu[i] {
                self.gl[i]
            } else if s > self.gu[i] {
                self.gu[i]
            } else {
                f64::NAN
            };
        }
        for i in 0..n {
            self.diag[i] = self.hl.val[self.hl.diag_pos(i)];
        }
        self.n_active = 0;
        for i in 0..m {
            if !self.bnd[i].is_nan() {
                self.n_active += 1;
                for &(a, ka) in &self.rows[i] {
                    self.diag[a] += rho * self.jac[ka] * self.jac[ka];
                }
            }
        }
        self.free.clear();
        for i in 0..n {
            let at_lo = self.x[i] <= self.xl[i] + eps && self.grad[i] > 0.0;
            let at_hi = self.x[i] >= self.xu[i] - eps && self.grad[i] < 0.0;
            self.is_free[i] = !(at_lo || at_hi);
            let hii = self.diag[i];
            if self.is_free[i] {
                self.pos[i] = self.free.len();
                self.free.push(i);
            } else {
                self.pos[i] = usize::MAX;
                self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
            }
        }
        for &i in &self.free {
            self.d[i] = 0.0;
        }
        // The model reads `dn` in full n-space: zero off the free set.
        self.dn.fill(0.0);
        let mut q_cur = 0.0;
        // Later passes start from the shift that worked in the previous one.
        let mut tau_pass = 0.0;
        self.passes = 0;
        for pass in 0..MODEL_PASSES {
            self.passes = pass + 1;
            let mut tau = tau_pass;
            let mut tries = usize::from(tau > 0.0);
            self.assemble(rho);
            loop {
                self.mv.copy_from_slice(&self.mm.val);
                if tau > 0.0 {
                    for &i in &self.free {
                        self.mv[self.mm.diag_pos(i)] += tau;
                    }
                }
                self.factors += 1;
                if self.chol.factor(&self.mv) {
                    break;
                }
                tries += 1;
                tau = if tries == 1 {
                    if self.tau_last == 0.0 {
                        1e-4
                    } else {
                        (self.tau_last / 3.0).max(1e-20)
                    }
                } else if self.tau_last == 0.0 && tries == 2 {
                    tau * 100.0
                } else {
                    tau * 8.0
                };
                if tau > 1e40 {
                    for i in 0..n {
                        let hii = self.diag[i];
                        self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
                    }
                    self.tau = f64::INFINITY;
                    return false;
                }
            }
            if tau > 0.0 {
                self.tau_last = tau;
            }
            self.tau = tau;
            tau_pass = tau;
            // Right-hand side -(grad f + rho J_A^T (s_A - b_A)) on F, in
            // n-space with zeros off F (identity rows there: stays zero).
            for i in 0..n {
                self.w[i] = if self.is_free[i] { -self.gf[i] } else { 0.0 };
            }
            for i in 0..m {
                if self.bnd[i].is_nan() {
                    continue;
                }
                let c = rho * (self.sh[i] - self.bnd[i]);
                for &(a, ka) in &self.rows[i] {
                    if self.is_free[a] {
                        self.w[a] -= c * self.jac[ka];
                    }
                }
            }
            self.chol.solve(&mut self.w);
            if !all_finite(&self.w) {
                return false;
            }
            // Damped step of the model from the current d_F towards the
            // minimizer of the current piece: q decreases monotonically, so
            // the passes cannot cycle and the final d has q(d) < q(0).
            let line = self.model_line(rho, tau);
            let mut t = 1.0;
            let mut took = false;
            for _ in 0..30 {
                let qn = self.model_at(&line, rho, t);
                if qn < q_cur {
                    q_cur = qn;
                    took = true;
                    break;
                }
                t *= 0.5;
            }
            if !took {
                break;
            }
            for &i in &self.free {
                self.d[i] += t * self.seg[i];
                self.dn[i] = self.d[i];
            }
            // The rows the model puts outside their intervals at d.
            let mut changed = false;
            for i in 0..m {
                let mut r = self.sh[i];
                for &(a, ka) in &self.rows[i] {
                    if self.pos[a] != usize::MAX {
                        r += self.jac[ka] * self.d[a];
                    }
                }
                let b = if r < self.gl[i] || self.gl[i] == self.gu[i] {
                    self.gl[i]
                } else if r > self.gu[i] {
                    self.gu[i]
                } else {
                    f64::NAN
                };
                let same = (b.is_nan() && self.bnd[i].is_nan()) || b == self.bnd[i];
                if !same {
                    changed = true;
                    self.bnd[i] = b;
                }
            }
            if t < 1.0 {
                changed = true;
            }
            if !changed {
                break;
            }
        }
        if q_cur >= 0.0 {
            // The model does not decrease along its own Newton steps
            // (nonconvex): scaled steepest descent.
            for i in 0..n {
                let hii = self.diag[i] + self.tau;
                self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
            }
            return false;
        }
        true
    }

    /// The step model of [`Cache::newton_dir`] (minus its value at 0) on
    /// the segment `d + t (w - d)` of the free set, as
    /// `q(t) = c0 + c1 t + c2 t^2 + sum_i rho/2 dist(a_i + t b_i, [l_i, u_i])^2
    /// - sum_i rho/2 dist(s_i, [l_i, u_i])^2`: returns `[c0, c1, c2, const]`
    /// and leaves `a_i`, `b_i` in `row_at`, `row_slope` and `w - d` in
    /// `seg`. [`Cache::model_at`] evaluates it.
    fn model_line(&mut self, rho: f64, tau: f64) -> [f64; 4] {
        self.dn.fill(0.0);
        self.seg.fill(0.0);
        for &i in &self.free {
            self.dn[i] = self.d[i];
            self.seg[i] = self.w[i] - self.d[i];
        }
        self.hl.mul(&self.dn, &mut self.hd);
        let (mut c0, mut c1, mut c2) = (0.0, 0.0, 0.5 * self.hl.quad(&self.seg));
        for &i in &self.free {
            let (di, ei) = (self.dn[i], self.seg[i]);
            c0 += self.gf[i] * di + 0.5 * di * self.hd[i] + 0.5 * tau * di * di;
            c1 += self.gf[i] * ei + ei * self.hd[i] + tau * di * ei;
            c2 += 0.5 * tau * ei * ei;
        }
        let mut base = 0.0;
        for i in 0..self.m {
            let s0 = self.sh[i];
            let (mut a, mut b) = (s0, 0.0);
            for &(c, kc) in &self.rows[i] {
                if self.pos[c] != usize::MAX {
                    a += self.jac[kc] * self.dn[c];
                    b += self.jac[kc] * self.seg[c];
                }
            }
            self.row_at[i] = a;
            self.row_slope[i] = b;
            let d0 = s0 - project(s0, self.gl[i], self.gu[i]);
            base += 0.5 * rho * d0 * d0;
        }
        [c0, c1, c2, base]
    }

    /// The step model at `d + t (w - d)`, from [`Cache::model_line`].
    fn model_at(&self, line: &[f64; 4], rho: f64, t: f64) -> f64 {
        let [c0, c1, c2, base] = *line;
        let mut q = c0 + t * (c1 + t * c2) - base;
        for i in 0..self.m {
            let r = self.row_at[i] + t * self.row_slope[i];
            let d1 = r - project(r, self.gl[i], self.gu[i]);
            q += 0.5 * rho * d1 * d1;
        }
        q
    }

    /// Minimize `psi` over the bounds from the current point, to projected
    /// gradient `omega`. On return `g`, `grad`, `yhat` are those of `x`.
    fn inner(
        &mut self,
        ev: &mut Evaluator<'_>,
        y: &[f64],
        rho: f64,
        omega: f64,
        max_iter: usize,
        deadline: &dyn Fn() -> bool,
    ) -> (Inner, String) {
        if !self.eval_point(ev, y, rho) {
            return (
                Inner::EvalError,
                "non-finite function values at the current point".into(),
            );
        }
        if !self.eval_grad(ev, y, rho) {
            return (
                Inner::EvalError,
                "non-finite derivatives at the current point".into(),
            );
        }
        let n = self.n;
        for _ in 0..max_iter {
            let pg = self.proj_grad();
            if pg <= omega {
                return (Inner::Converged, String::new());
            }
            if deadline() {
                return (Inner::TimeLimit, String::new());
            }
            if let Some(kind) = ev.budget_reached() {
                return (Inner::EvalLimit, ev.budget.stop_message(kind, &ev.stats));
            }
            if !self.eval_hess(ev) {
                return (
                    Inner::EvalError,
                    "non-finite Hessian at an accepted point".into(),
                );
            }
            let mut newton = self.newton_dir(y, rho);
            self.passes_total += self.passes;
            // Projected Armijo search along the arc x(a) = P(x + a d): the
            // decrease must be at least 1e-4 of the linear prediction
            // grad . (x(a) - x) (negative for the projected Newton
            // direction, see `newton_dir`). Non-finite trial values cut the
            // step by 4, insufficient decrease by 2.
            let noise = 10.0 * f64::EPSILON * self.psi.abs().max(1.0);
            let xnorm = norm_inf(&self.x);
            let mut alpha = 1.0;
            let mut accepted = false;
            let mut saw_nonfinite = false;
            for _ in 0..100 {
                let mut lin = 0.0;
                let mut moved: f64 = 0.0;
                for i in 0..n {
                    let t = project(self.x[i] + alpha * self.d[i], self.xl[i], self.xu[i]);
                    self.xt[i] = t;
                    lin += self.grad[i] * (t - self.x[i]);
                    moved = moved.max((t - self.x[i]).abs());
                }
                if moved <= 1e-16 * (1.0 + xnorm) {
                    break;
                }
                if lin >= 0.0 {
                    if newton {
                        // Projection destroyed descent: fall back on the
                        // scaled steepest-descent direction (descent under
                        // projection component by component).
                        for i in 0..n {
                            let hii = self.diag[i] + self.tau.min(1e300);
                            self.d[i] = -self.grad[i] / if hii > 1e-8 { hii } else { 1.0 };
                        }
                        newton = false;
                        alpha = 1.0;
                        continue;
                    }
                    break;
                }
                let pt = self.trial_psi(ev, y, rho);
                if !pt.is_finite() {
                    saw_nonfinite = true;
                    alpha *= 0.25;
                    continue;
                }
                if pt <= self.psi + 1e-4 * lin || (-lin <= noise && pt <= self.psi + noise) {
                    std::mem::swap(&mut self.x, &mut self.xt);
                    std::mem::swap(&mut self.g, &mut self.gt);
                    self.psi = pt;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                if saw_nonfinite {
                    return (
                        Inner::EvalError,
                        "every trial step had non-finite function values".into(),
                    );
                }
                return (Inner::Stalled, "no step gives sufficient decrease".into());
            }
            self.inner_iters += 1;
            if self.debug {
                println!(
                    "    inner {:5}  psi {:+.10e}  pg {:.2e}  free {}/{}  rows {} -> {} ({} passes)  eig {} (+{:.1e})  tau {:.1e}  alpha {:.2e}{}",
                    self.inner_iters,
                    self.psi,
                    pg,
                    self.free.len(),
                    self.n,
                    self.n_active,
                    (0..self.m)
                        .filter(|&i| {
                            let s = self.g[i] + y[i] / rho;
                            self.gl[i] == self.gu[i] || s < self.gl[i] || s > self.gu[i]
                        })
                        .count(),
                    self.passes,
                    self.eig_count,
                    self.eig_added,
                    self.tau,
                    alpha,
                    if newton { "" } else { "  (gradient)" }
                );
            }
            if !self.eval_grad(ev, y, rho) {
                return (
                    Inner::EvalError,
                    "non-finite derivatives at an accepted point".into(),
                );
            }
        }
        if self.proj_grad() <= omega {
            (Inner::Converged, String::new())
        } else {
            (Inner::IterLimit, String::new())
        }
    }

    /// `V = ||g - P(g + y/rho)||_inf` at the current `g`.
    fn v_measure(&self, y: &[f64], rho: f64) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.m {
            let s = self.g[i] + y[i] / rho;
            v = v.max((self.g[i] - project(s, self.gl[i], self.gu[i])).abs());
        }
        v
    }

    /// Stationarity of the infeasibility `1/2 ||g - P(g)||^2` over the bounds,
    /// relative: `||x - P(x - J^T r)|| / (||r|| max(1, ||J||_max))`.
    fn infeasibility_stationarity(&mut self) -> f64 {
        let n = self.n;
        // Reuse w as J^T r.
        self.w[..n].fill(0.0);
        let mut rmax: f64 = 0.0;
        for k in 0..self.jac.len() {
            let i = self.jac_rows[k];
            let r = self.g[i] - project(self.g[i], self.gl[i], self.gu[i]);
            self.w[self.jac_cols[k]] += r * self.jac[k];
        }
        for i in 0..self.m {
            rmax = rmax.max((self.g[i] - project(self.g[i], self.gl[i], self.gu[i])).abs());
        }
        let mut s: f64 = 0.0;
        for i in 0..n {
            let p = project(self.x[i] - self.w[i], self.xl[i], self.xu[i]);
            s = s.max((self.x[i] - p).abs());
        }
        let jmax = norm_inf(&self.jac).max(1.0);
        if rmax > 0.0 {
            s / (rmax * jmax)
        } else {
            f64::INFINITY
        }
    }

    /// Ipopt-style scaling of the stationarity test (as in the SQP backend):
    /// `s_d = max(100, (||y||_1 + ||z||_1) / (m + n)) / 100`, with `z` the
    /// bound multipliers implied by `grad` at the current point.
    fn s_d(&self, y: &[f64]) -> f64 {
        let mut l1: f64 = y.iter().map(|a| a.abs()).sum();
        for i in 0..self.n {
            let at_lo = self.x[i] <= self.xl[i] && self.grad[i] > 0.0;
            let at_hi = self.x[i] >= self.xu[i] && self.grad[i] < 0.0;
            if at_lo || at_hi {
                l1 += self.grad[i].abs();
            }
        }
        (l1 / ((self.m + self.n).max(1) as f64)).max(100.0) / 100.0
    }
}

fn validate_problem(nlp: &dyn Nlp) -> Result<(), SolverError> {
    let n = nlp.num_vars();
    let m = nlp.num_cons();
    let (xl, xu) = nlp.var_bounds();
    let (gl, gu) = nlp.con_bounds();
    if xl.len() != n
        || xu.len() != n
        || nlp.initial_point().len() != n
        || gl.len() != m
        || gu.len() != m
    {
        return Err(SolverError::InvalidProblem(
            "bound / initial point lengths do not match the problem size".into(),
        ));
    }
    for (what, lo, hi) in [("variable", xl, xu), ("row", gl, gu)] {
        for i in 0..lo.len() {
            if lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i] {
                return Err(SolverError::InvalidProblem(format!(
                    "{what} {i} has bounds [{}, {}]",
                    lo[i], hi[i]
                )));
            }
        }
    }
    let js = nlp.jacobian_structure();
    let hs = nlp.hessian_structure();
    if js.rows.iter().any(|&r| r >= m) || js.cols.iter().any(|&c| c >= n) {
        return Err(SolverError::InvalidProblem(
            "Jacobian structure out of range".into(),
        ));
    }
    if hs.rows.iter().zip(&hs.cols).any(|(&r, &c)| r >= n || c > r) {
        return Err(SolverError::InvalidProblem(
            "Hessian structure must be lower triangular and in range".into(),
        ));
    }
    Ok(())
}

impl Solver for Alm {
    fn name(&self) -> &'static str {
        "alm"
    }

    fn enforces_budget(&self) -> bool {
        true
    }

    fn check_settings(&self, settings: &Settings) -> Result<(), SolverError> {
        settings.validate()?;
        Params::from_settings(settings).map(|_| ())
    }

    fn solve(
        &self,
        nlp: &dyn Nlp,
        settings: &Settings,
        warm: Option<&WarmStart>,
    ) -> Result<Outcome, SolverError> {
        settings.validate()?;
        validate_problem(nlp)?;
        let params = Params::from_settings(settings)?;
        let start = Instant::now();
        let deadline = || start.elapsed().as_secs_f64() > settings.time_limit_s;
        let mut ev = Evaluator::with_budget(nlp, &settings.budget);
        let mut c = Cache::new(nlp, params.eigen)?;
        c.debug = settings.print_level >= 2;
        if c.debug {
            println!(
                "alm: n {}, m {}, generalized Hessian pattern {} entries ({} distinct row column sets), Cholesky factor {} entries, {}",
                c.n,
                c.m,
                c.mm.nnz(),
                c.set_cols.len(),
                c.chol.len_l(),
                if c.eig_blocks.is_empty() {
                    "shift tau I".to_string()
                } else {
                    format!(
                        "eigenvalue modification on {} block(s) of the Hessian of the Lagrangian (largest {})",
                        c.eig_blocks.len(),
                        c.eig_blocks.iter().map(|b| b.len()).max().unwrap_or(0)
                    )
                }
            );
        }
        let (n, m) = (c.n, c.m);

        let mut y = vec![0.0; m];
        if settings.warm_start {
            if let Some(w) = warm {
                if w.lambda.len() != m {
                    return Err(SolverError::InvalidProblem(format!(
                        "warm start has {} constraint multipliers, the problem {m}",
                        w.lambda.len()
                    )));
                }
                y.copy_from_slice(&w.lambda);
            }
        }
        let (feas_tol, opt_tol) = (settings.feasibility_tol, settings.optimality_tol);
        let mut rho = params.rho_init;
        // Inner tolerance: 0.1, falling; at once the final one without rows
        // or with a warm start.
        let warm_started = settings.warm_start && warm.is_some();
        let mut omega = if m == 0 || warm_started {
            opt_tol
        } else {
            opt_tol.max(1e-1)
        };
        let mut v_prev = f64::INFINITY;
        let mut history = Vec::new();
        let mut status = Status::IterationLimit;
        let mut message = String::new();
        let mut iterations = 0;
        let mut stalls = 0;
        let mut lambda = y.clone();
        // Whether the last outer iterate met the tolerances themselves.
        let mut met_tol = false;

        // Record 0: the (projected) starting point.
        let f0 = ev.objective(&c.x);
        ev.constraints(&c.x, &mut c.g);
        if !f0.is_finite() || !all_finite(&c.g) {
            status = Status::EvaluationError;
            message = "non-finite function values at the starting point".into();
        } else {
            history.push(IterRecord {
                iter: 0,
                objective: f0,
                primal_infeasibility: max_violation(nlp, &c.x, &c.g),
                dual_infeasibility: f64::NAN,
                step_length: 0.0,
                penalty: rho,
                elapsed_s: start.elapsed().as_secs_f64(),
            });
        }
        let mut x_prev = c.x.clone();

        if status != Status::EvaluationError {
            for k in 1..=settings.max_iterations {
                iterations = k;
                // The inner tolerance is scaled like the outer stationarity
                // test (s_d of the current multipliers).
                let sd_y = (y.iter().map(|a| a.abs()).sum::<f64>() / ((m + n).max(1) as f64))
                    .max(100.0)
                    / 100.0;
                let (inner, why) = c.inner(
                    &mut ev,
                    &y,
                    rho,
                    omega * sd_y,
                    params.inner_max_iter,
                    &deadline,
                );
                match inner {
                    Inner::EvalError => {
                        status = Status::EvaluationError;
                        message = why;
                        break;
                    }
                    Inner::TimeLimit => {
                        status = Status::TimeLimit;
                        break;
                    }
                    Inner::EvalLimit => {
                        status = Status::EvaluationLimit;
                        message = why;
                        break;
                    }
                    Inner::Stalled => stalls += 1,
                    Inner::Converged | Inner::IterLimit => stalls = 0,
                }
                // Outer update. `c.g`, `c.yhat`, `c.grad` belong to `c.x`.
                let v = c.v_measure(&y, rho);
                for i in 0..m {
                    y[i] = c.yhat[i].clamp(-1e12, 1e12);
                }
                lambda.copy_from_slice(&y);
                let f = ev.objective(&c.x);
                let viol = max_violation(nlp, &c.x, &c.g);
                let pg = c.proj_grad();
                let step =
                    c.x.iter()
                        .zip(&x_prev)
                        .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
                x_prev.copy_from_slice(&c.x);
                history.push(IterRecord {
                    iter: k,
                    objective: f,
                    primal_infeasibility: viol,
                    dual_infeasibility: pg,
                    step_length: step,
                    penalty: rho,
                    elapsed_s: start.elapsed().as_secs_f64(),
                });
                if settings.print_level > 0 {
                    println!(
                        "alm {k:4}  f {f:+.8e}  viol {viol:.2e}  V {v:.2e}  pg {pg:.2e}  rho {rho:.1e}  omega {omega:.1e}  inner {:?} ({} total{})",
                        inner,
                        c.inner_iters,
                        if c.debug {
                            format!(", {} model passes, {} factorizations", c.passes_total, c.factors)
                        } else {
                            String::new()
                        }
                    );
                }
                let s_d = c.s_d(&y);
                let stationary = pg <= opt_tol * s_d;
                met_tol = viol <= feas_tol && v <= feas_tol && stationary;
                if viol <= FEAS_TARGET * feas_tol && v <= FEAS_TARGET * feas_tol && stationary {
                    status = Status::Converged;
                    break;
                }
                if v > feas_tol && rho >= 1e8 && v > 0.9 * v_prev && !met_tol {
                    let s = c.infeasibility_stationarity();
                    if s <= 1e-3 {
                        status = Status::LocallyInfeasible;
                        message = format!(
                            "constraint violation {viol:.3e} stopped decreasing at rho = {rho:.1e}; the point is stationary for the infeasibility (relative {s:.1e})"
                        );
                        break;
                    }
                    if rho >= params.rho_max {
                        status = Status::Stalled;
                        message = format!(
                            "penalty at its cap {:.1e}, violation {viol:.3e} not decreasing",
                            params.rho_max
                        );
                        break;
                    }
                }
                if stalls >= 3 {
                    status = Status::Stalled;
                    message = why;
                    break;
                }
                if v > FEAS_TARGET * feas_tol && v > params.decrease_factor * v_prev {
                    rho = (rho * params.rho_factor).min(params.rho_max);
                }
                v_prev = v;
                // Once the subproblem solution is feasible to the target,
                // solve the next one to the final accuracy.
                omega = if v <= FEAS_TARGET * feas_tol {
                    opt_tol
                } else {
                    (omega * 0.1).max(opt_tol)
                };
                if deadline() {
                    status = Status::TimeLimit;
                    break;
                }
                if let Some(kind) = ev.budget_reached() {
                    status = Status::EvaluationLimit;
                    message = ev.budget.stop_message(kind, &ev.stats);
                    break;
                }
            }
        }

        if met_tol && matches!(status, Status::IterationLimit | Status::Stalled) {
            // The stricter internal target was not reached, the requested
            // tolerances were.
            status = Status::Converged;
        }

        // Final quantities on the original problem at the final point.
        let x = c.x.clone();
        let objective = ev.objective(&x);
        ev.constraints(&x, &mut c.g);
        let max_viol = if objective.is_finite() && all_finite(&c.g) {
            max_violation(nlp, &x, &c.g)
        } else {
            f64::INFINITY
        };
        // grad f + J^T lambda, and z from the active bounds.
        let mut r = vec![0.0; n];
        ev.gradient(&x, &mut r);
        ev.jacobian(&x, &mut c.jac);
        for k in 0..c.jac.len() {
            r[c.jac_cols[k]] += lambda[c.jac_rows[k]] * c.jac[k];
        }
        let mut z = vec![0.0; n];
        for i in 0..n {
            let at_lo = x[i] <= c.xl[i] && r[i] > 0.0;
            let at_hi = x[i] >= c.xu[i] && r[i] < 0.0;
            if at_lo || at_hi {
                z[i] = -r[i];
            }
        }
        let kkt = r.iter().zip(&z).fold(0.0f64, |a, (p, q)| {
            let v = (p + q).abs();
            if v.is_nan() {
                f64::INFINITY
            } else {
                a.max(v)
            }
        });
        if status == Status::Converged && (max_viol.is_nan() || max_viol > feas_tol) {
            // Never report success with violated constraints.
            status = Status::Stalled;
            message = format!("final violation {max_viol:.3e} exceeds feasibility_tol");
        }
        let total = start.elapsed().as_secs_f64();
        ev.stats.total_time_s = total;
        ev.stats.linalg_time_s = (total - ev.stats.eval_time_s).max(0.0);
        let summary = format!(
            "{} outer / {} inner iterations, rho = {rho:.1e}",
            iterations, c.inner_iters
        );
        let message = if message.is_empty() {
            summary
        } else {
            format!("{message}; {summary}")
        };
        Ok(Outcome {
            solver: "alm".into(),
            status,
            x,
            lambda,
            z,
            objective,
            max_violation: max_viol,
            kkt_residual: kkt,
            iterations,
            history,
            stats: ev.stats,
            message,
            counters: Default::default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_option_tables_defaults_are_the_struct_defaults() {
        let mut s = Settings::default();
        for o in crate::options::ALM {
            s = s.with_option(o.name, o.default);
        }
        assert_eq!(Params::from_settings(&s).unwrap(), Params::default());
    }
}
