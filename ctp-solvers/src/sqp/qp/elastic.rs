//! The elastic QP (Sl1QP; Fletcher's l1 QP, Fletcher 1985, as in Gould,
//! Orban and Toint's S l1 QP): `min 1/2 d'Hd + g'd + nu * sum(t)` subject
//! to the linearized rows relaxed by nonnegative elastic slacks `t` on the
//! rows violated at `d = 0` (one per inequality row, two per equality
//! row; equalities in clarabel's zero cone), the other rows and the bounds
//! hard, solved by clarabel. The iterates stay inside the bounds, so
//! `d = 0` with the slacks at the violations is feasible: the QP is
//! feasible and bounded at every iterate, and its value is the l1-penalty
//! model. (Slacks on every row made clarabel's KKT system several times
//! larger: a generated 4-aircraft solve with every obstacle row spent
//! about a third of its time in it.)

use super::{QpData, QpSol};
use crate::dual_qp::DualQpError;
use crate::eval::all_finite;
use crate::sqp::hessian::Model;
use crate::sqp::rows::{is_eq, row_viol};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// No row of clarabel's system.
const NONE: usize = usize::MAX;

/// The elastic QP over `rows` with slack weight `nu` (`m` rows in all);
/// `accept_inaccurate`: take an inaccurate interior-point iterate (the
/// last QP retry) as a direction, the line search judging it.
pub(in crate::sqp) fn solve(
    q: &QpData<'_>,
    rows: &[usize],
    nu: f64,
    m: usize,
    accept_inaccurate: bool,
) -> Result<QpSol, String> {
    let mut step = by_clarabel(q, rows, Some(nu), m, accept_inaccurate).map_err(|f| match f {
        Failure::Status(s) => format!("QP status {s:?}"),
        Failure::Other(e) => e,
    })?;
    step.elastic = true;
    Ok(step)
}

/// The plain QP (no elastic slacks) over `rows` by clarabel, its inactive
/// sides' multipliers zero (a side is active where its multiplier exceeds
/// its slack, as in [`crate::ipm_qp`]): the sparse path's plain QP
/// (`sparse_qp = clarabel`) and the cold QP of `cold_qp = clarabel`.
/// `Infeasible` when clarabel finds no point.
pub(in crate::sqp) fn solve_plain(
    q: &QpData<'_>,
    rows: &[usize],
    m: usize,
) -> Result<QpSol, DualQpError> {
    by_clarabel(q, rows, None, m, false).map_err(|f| match f {
        Failure::Status(SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible) => {
            DualQpError::Infeasible
        }
        Failure::Status(SolverStatus::MaxIterations | SolverStatus::MaxTime) => {
            DualQpError::IterationLimit
        }
        _ => DualQpError::NonFinite,
    })
}

/// Why clarabel gave no step.
enum Failure {
    Status(SolverStatus),
    Other(String),
}

/// The QP over `rows` by clarabel: elastic with slack weight `nu` on the
/// rows violated at `d = 0`, plain (no slacks) without.
fn by_clarabel(
    q: &QpData<'_>,
    rows: &[usize],
    nu: Option<f64>,
    m: usize,
    accept_inaccurate: bool,
) -> Result<QpSol, Failure> {
    let n = q.n;
    let (slack0, ns) = match nu {
        Some(_) => slack_layout(q, rows),
        None => (vec![NONE; rows.len()], 0),
    };
    let nv = n + ns;
    let p = upper_triangle(q.h, n, nv);
    let mut qv = vec![nu.unwrap_or(0.0); nv];
    qv[..n].copy_from_slice(q.grad);
    let sys = System::build(q, rows, &slack0, nv);
    let a = CscMatrix::new_from_triplets(sys.b.len(), nv, sys.ai, sys.aj, sys.av);
    let mut cones = Vec::new();
    if sys.nzero > 0 {
        cones.push(SupportedConeT::ZeroConeT(sys.nzero));
    }
    if sys.b.len() > sys.nzero {
        cones.push(SupportedConeT::NonnegativeConeT(sys.b.len() - sys.nzero));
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
        .map_err(|e| Failure::Other(format!("clarabel settings: {e}")))?;
    let mut solver = DefaultSolver::new(&p, &qv, &a, &sys.b, &cones, settings)
        .map_err(|e| Failure::Other(format!("clarabel setup: {e:?}")))?;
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
        s => return Err(Failure::Status(s)),
    }
    if !all_finite(&sol.x) || !all_finite(&sol.z) {
        return Err(Failure::Other("QP returned non-finite values".into()));
    }
    let zz: Vec<f64> = match nu {
        Some(_) => sol.z.clone(),
        // (the equalities of the zero cone are always active)
        None => (0..sol.z.len())
            .map(|r| match r < sys.nzero || sol.z[r] > sol.s[r] {
                true => sol.z[r],
                false => 0.0,
            })
            .collect(),
    };
    let (lambda, z) = sys.rows.multipliers(&zz, rows, m, n);
    Ok(q.step(&sol.x[..n], rows.iter().copied(), lambda, z, sol.iterations))
}

/// The first slack of each of `rows` (`NONE`: a hard row): the rows
/// violated at `d = 0` are elastic, equality rows with two slacks,
/// inequality rows with one; and the number of slacks.
fn slack_layout(q: &QpData<'_>, rows: &[usize]) -> (Vec<usize>, usize) {
    let mut slack0 = Vec::with_capacity(rows.len());
    let mut ns = 0usize;
    for &i in rows {
        if row_viol(q.c[i], q.gl[i], q.gu[i]) > 0.0 {
            slack0.push(q.n + ns);
            ns += if is_eq(q.gl[i], q.gu[i]) { 2 } else { 1 };
        } else {
            slack0.push(NONE);
        }
    }
    (slack0, ns)
}

/// `P`: the upper triangle of `H` (nonzeros) in the `d` block of the
/// `nv` variables.
fn upper_triangle(h: &Model, n: usize, nv: usize) -> CscMatrix<f64> {
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    match h {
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
    CscMatrix::new_from_triplets(nv, nv, pi, pj, pv)
}

/// Where each QP row and bound side went in clarabel's system (`NONE`:
/// nowhere), to read the multipliers back.
struct RowMap {
    eq_row: Vec<usize>,
    lo_row: Vec<usize>,
    hi_row: Vec<usize>,
    fixed_row: Vec<usize>,
    xlo_row: Vec<usize>,
    xhi_row: Vec<usize>,
}

impl RowMap {
    /// The row multipliers (full length `m`, the SQP's sign convention)
    /// and the bound multipliers from clarabel's `zz`; the step box's
    /// sides are not bound multipliers and are dropped.
    fn multipliers(&self, zz: &[f64], rows: &[usize], m: usize, n: usize) -> (Vec<f64>, Vec<f64>) {
        let get = |r: usize| if r != NONE { zz[r] } else { 0.0 };
        let mut lambda = vec![0.0; m];
        for (a, &i) in rows.iter().enumerate() {
            let mut l = 0.0;
            if self.eq_row[a] != NONE {
                l += get(self.eq_row[a]);
            }
            if self.lo_row[a] != NONE {
                l -= get(self.lo_row[a]);
            }
            if self.hi_row[a] != NONE {
                l += get(self.hi_row[a]);
            }
            lambda[i] = l;
        }
        let mut z = vec![0.0; n];
        for j in 0..n {
            if self.fixed_row[j] != NONE {
                z[j] += get(self.fixed_row[j]);
            }
            if self.xlo_row[j] != NONE {
                z[j] -= get(self.xlo_row[j]);
            }
            if self.xhi_row[j] != NONE {
                z[j] += get(self.xhi_row[j]);
            }
        }
        (lambda, z)
    }
}

/// Clarabel's `A s.t. b - A x` in the cones (triplets), the zero cone
/// first (`nzero` rows), and the map back to the QP's rows.
struct System {
    ai: Vec<usize>,
    aj: Vec<usize>,
    av: Vec<f64>,
    b: Vec<f64>,
    nzero: usize,
    rows: RowMap,
}

impl System {
    fn build(q: &QpData<'_>, rows: &[usize], slack0: &[usize], nv: usize) -> Self {
        let (k, n) = (rows.len(), q.n);
        let mut s = System {
            ai: Vec::new(),
            aj: Vec::new(),
            av: Vec::new(),
            b: Vec::new(),
            nzero: 0,
            rows: RowMap {
                eq_row: vec![NONE; k],
                lo_row: vec![NONE; k],
                hi_row: vec![NONE; k],
                fixed_row: vec![NONE; n],
                xlo_row: vec![NONE; n],
                xhi_row: vec![NONE; n],
            },
        };
        s.equalities(q, rows, slack0);
        s.nzero = s.b.len();
        s.inequalities(q, rows, slack0);
        for j in n..nv {
            s.push(j, -1.0, 0.0);
        }
        s.bounds(q);
        s
    }

    /// The next row's index.
    fn next(&self) -> usize {
        self.b.len()
    }

    /// A row `sign * x_j` with right-hand side `b`.
    fn push(&mut self, j: usize, sign: f64, b: f64) {
        let r = self.next();
        self.ai.push(r);
        self.aj.push(j);
        self.av.push(sign);
        self.b.push(b);
    }

    /// The entries of QP row `i` times `sign` in the next row.
    fn push_jacobian_row(&mut self, q: &QpData<'_>, i: usize, sign: f64) {
        let r = self.next();
        for k in q.csr.ptr[i]..q.csr.ptr[i + 1] {
            self.ai.push(r);
            self.aj.push(q.csr.col[k]);
            self.av.push(sign * q.jac[q.csr.src[k]]);
        }
    }

    /// An entry `v` in column `j` of the next row.
    fn entry(&mut self, j: usize, v: f64) {
        self.ai.push(self.next());
        self.aj.push(j);
        self.av.push(v);
    }

    /// Zero cone: equality rows `J d - p + s = e - c`; fixed variables
    /// `d = 0`.
    fn equalities(&mut self, q: &QpData<'_>, rows: &[usize], slack0: &[usize]) {
        for (a, &i) in rows.iter().enumerate() {
            if is_eq(q.gl[i], q.gu[i]) {
                self.push_jacobian_row(q, i, 1.0);
                if slack0[a] != NONE {
                    self.entry(slack0[a], -1.0);
                    self.entry(slack0[a] + 1, 1.0);
                }
                self.rows.eq_row[a] = self.next();
                self.b.push(q.gl[i] - q.c[i]);
            }
        }
        for j in 0..q.n {
            if q.xl[j] == q.xu[j] {
                self.rows.fixed_row[j] = self.next();
                self.push(j, 1.0, q.xl[j] - q.x[j]);
            }
        }
    }

    /// Nonnegative cone: the sides of the inequality rows, with their
    /// slack where elastic.
    fn inequalities(&mut self, q: &QpData<'_>, rows: &[usize], slack0: &[usize]) {
        for (a, &i) in rows.iter().enumerate() {
            if is_eq(q.gl[i], q.gu[i]) {
                continue;
            }
            if q.gl[i].is_finite() {
                // c + J d + t >= gl  <=>  -J d - t <= c - gl
                self.push_jacobian_row(q, i, -1.0);
                if slack0[a] != NONE {
                    self.entry(slack0[a], -1.0);
                }
                self.rows.lo_row[a] = self.next();
                self.b.push(q.c[i] - q.gl[i]);
            }
            if q.gu[i].is_finite() {
                // c + J d - t <= gu  <=>  J d - t <= gu - c
                self.push_jacobian_row(q, i, 1.0);
                if slack0[a] != NONE {
                    self.entry(slack0[a], -1.0);
                }
                self.rows.hi_row[a] = self.next();
                self.b.push(q.gu[i] - q.c[i]);
            }
        }
    }

    /// Bounds `x_l <= x + d <= x_u`, intersected with the box
    /// `|d|_inf <= radius` (the step-size safeguard); a box side is not
    /// mapped back (its multiplier is not a bound multiplier).
    fn bounds(&mut self, q: &QpData<'_>) {
        for j in 0..q.n {
            if q.xl[j] == q.xu[j] {
                continue;
            }
            let lo_gap = (q.x[j] - q.xl[j]).max(0.0);
            let hi_gap = (q.xu[j] - q.x[j]).max(0.0);
            if lo_gap.min(q.radius).is_finite() {
                if lo_gap <= q.radius {
                    self.rows.xlo_row[j] = self.next();
                }
                self.push(j, -1.0, lo_gap.min(q.radius));
            }
            if hi_gap.min(q.radius).is_finite() {
                if hi_gap <= q.radius {
                    self.rows.xhi_row[j] = self.next();
                }
                self.push(j, 1.0, hi_gap.min(q.radius));
            }
        }
    }
}
