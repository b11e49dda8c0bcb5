//! The ALM's per-solve cache: the problem's data, the current and trial
//! points with their function values and derivatives, the sparse patterns
//! of the Hessian of the Lagrangian and of the generalized Hessian (built
//! once per solve) and their factorization, and the measures the outer
//! loop reads (module docs of [`super`]).

// Index loops over several parallel arrays read more clearly here.
#![allow(clippy::needless_range_loop)]

use super::project;
use crate::api::SolverError;
use crate::eval::{all_finite, norm_inf, Evaluator};
use crate::sparse::{SpSym, SparseChol};
use ctp_autodiff::{Nlp, Sparsity};

/// Largest connected block of the Hessian of the Lagrangian for the
/// eigenvalue modification (its dense eigendecomposition costs about
/// `9 k^3`); a larger block leaves the shift `tau I` alone. Measured
/// 2026-12-17 on 8 generated aircraft (one N_c = 100 solve of the peer
/// NLP, one block of 488 variables): 400 (shift) stopped at the 60 s limit,
/// 1000 (eigen) converged in 17.4 s, 7 outer iterations, the SQP's J. On 16
/// aircraft at N_c = 25 (976 variables) both stopped at a 150 s limit,
/// after 4 (eigen) and 5 (shift) outer iterations.
const EIGEN_BLOCK_MAX: usize = 1000;

/// Everything the inner and outer loops need, allocated once per solve.
pub(super) struct Cache {
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) xl: Vec<f64>,
    pub(super) xu: Vec<f64>,
    pub(super) gl: Vec<f64>,
    pub(super) gu: Vec<f64>,
    /// Jacobian entries of each row: `(column, index into jac values)`.
    pub(super) rows: Vec<Vec<(usize, usize)>>,
    pub(super) jac_rows: Vec<usize>,
    pub(super) jac_cols: Vec<usize>,
    /// Current point and its data: constraint values, `psi` (without its
    /// constant), objective gradient, `grad psi = grad f + J^T yhat`,
    /// Jacobian values, multiplier estimate `yhat`.
    pub(super) x: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) psi: f64,
    pub(super) gf: Vec<f64>,
    pub(super) grad: Vec<f64>,
    pub(super) jac: Vec<f64>,
    pub(super) yhat: Vec<f64>,
    /// Trial point and its constraint values.
    pub(super) xt: Vec<f64>,
    pub(super) gt: Vec<f64>,
    /// Hessian values as the NLP returns them; the Hessian of the
    /// Lagrangian `H_L` as a [`SpSym`] (its structure plus the diagonal)
    /// and the position in it of each entry of `hv`.
    pub(super) hv: Vec<f64>,
    pub(super) hl: SpSym,
    pub(super) hl_pos: Vec<usize>,
    /// Eigenvalue modification of `H_L` (`hessian_modification = eigen`;
    /// empty when off): the connected blocks of the structure of `H_L`
    /// (whose pattern in `hl` is then every entry of each block, so the
    /// modified matrix fits it), for each block the position in `hl.val` of
    /// each of its `k x k` entries (row-major, both triangles) and one
    /// dense scratch block; eigenvalues raised at the last evaluation and
    /// the most added.
    pub(super) eig_blocks: Vec<Vec<usize>>,
    pub(super) eig_pos: Vec<Vec<usize>>,
    pub(super) eig_a: Vec<f64>,
    pub(super) eig_count: usize,
    pub(super) eig_added: f64,
    /// Generalized Hessian `M` of the current pass (pattern: `H_L`, the
    /// clique of every row, the diagonal; non-free variables get an
    /// identity row and column); position in `mm` of each entry of `hl`;
    /// values handed to the factorization (`mm` plus the shift).
    pub(super) mm: SpSym,
    pub(super) hl_in_mm: Vec<usize>,
    pub(super) mv: Vec<f64>,
    /// The rows' distinct column sets (sorted, duplicates merged): each
    /// set's columns, the positions in `mm` of its upper-triangle clique
    /// (`(a, b)` for `a <= b` in the set, row by row), the set of each row
    /// and, for each Jacobian entry of a row (same order as `rows`), the
    /// slot of its column in the set; scratch for one row's merged values.
    pub(super) set_cols: Vec<Vec<usize>>,
    pub(super) set_pos: Vec<Vec<u32>>,
    pub(super) row_set: Vec<usize>,
    pub(super) row_slot: Vec<Vec<usize>>,
    pub(super) u: Vec<f64>,
    /// Symbolic analysis of `mm` (once per solve) and the numeric factor.
    pub(super) chol: SparseChol,
    /// Newton direction; scratch vector.
    pub(super) d: Vec<f64>,
    pub(super) w: Vec<f64>,
    pub(super) free: Vec<usize>,
    pub(super) is_free: Vec<bool>,
    /// Shifted row values `g + y/rho`; the bound each row is outside of in
    /// the step model (NaN: inside); diagonal of the generalized Hessian;
    /// position of each variable in `free` (`usize::MAX`: not free); model
    /// passes of the last direction.
    pub(super) sh: Vec<f64>,
    pub(super) bnd: Vec<f64>,
    /// Trial direction of the step model.
    pub(super) dn: Vec<f64>,
    /// The step model along one pass's segment `d + t (w - d)`: the
    /// direction `w - d` on the free set, `H_L d` (scratch), and per row
    /// the linearized value at `d` and its slope (so each backtracking
    /// trial costs O(m), not a walk over the rows' nonzeros).
    pub(super) seg: Vec<f64>,
    pub(super) hd: Vec<f64>,
    pub(super) row_at: Vec<f64>,
    pub(super) row_slope: Vec<f64>,
    pub(super) diag: Vec<f64>,
    pub(super) pos: Vec<usize>,
    pub(super) passes: usize,
    /// Shift of the last successful factorization (Ipopt-style memory).
    pub(super) tau_last: f64,
    /// Shift used for the current direction.
    pub(super) tau: f64,
    pub(super) inner_iters: usize,
    /// Model passes and sparse factorizations over the solve (print level 2).
    pub(super) passes_total: usize,
    pub(super) factors: usize,
    /// Print one line per inner iteration (print level 2).
    pub(super) debug: bool,
    /// Rows in the generalized Hessian at the last inner iteration.
    pub(super) n_active: usize,
}

impl Cache {
    pub(super) fn new(nlp: &dyn Nlp, eigen: bool) -> Result<Self, SolverError> {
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
        let (eig_blocks, hl, eig_pos) = hl_pattern(n, hs, eigen);
        let kmax = eig_blocks.iter().map(|b| b.len()).max().unwrap_or(0);
        let hl_pos: Vec<usize> = (0..hs.nnz())
            .map(|k| hl.find(hs.rows[k], hs.cols[k]).expect("in pattern"))
            .collect();
        let (set_cols, row_set, row_slot) = row_sets(&rows);
        let (mm, hl_in_mm, set_pos) = generalized_pattern(n, &hl, &set_cols)?;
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

    /// The per-solve counters of [`crate::Outcome::counters`]: inner
    /// iterations (the ones `max_iterations` bounds), model passes and
    /// sparse factorizations.
    pub(super) fn counters(&self) -> std::collections::BTreeMap<String, u64> {
        [
            ("inner_iterations", self.inner_iters),
            ("model_passes", self.passes_total),
            ("factorizations", self.factors),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v as u64))
        .collect()
    }

    /// `psi(x) - f(x) + sum_i y_i^2 / (2 rho)`, i.e. the penalty part
    /// `sum_i rho/2 dist(g_i + y_i/rho, [l_i, u_i])^2` (the constant is left
    /// out: it does not change the minimizer and only costs digits).
    pub(super) fn penalty(&self, g: &[f64], y: &[f64], rho: f64) -> f64 {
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
    pub(super) fn trial_psi(&mut self, ev: &mut Evaluator<'_>, y: &[f64], rho: f64) -> f64 {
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
    pub(super) fn eval_point(&mut self, ev: &mut Evaluator<'_>, y: &[f64], rho: f64) -> bool {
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
    pub(super) fn eval_grad(&mut self, ev: &mut Evaluator<'_>, y: &[f64], rho: f64) -> bool {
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
    pub(super) fn eval_hess(&mut self, ev: &mut Evaluator<'_>) -> bool {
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

    /// `||x - P(x - grad)||_inf` for the gradient in `grad` (at a multiplier
    /// estimate `yhat`, the projected gradient of the Lagrangian).
    pub(super) fn proj_grad(&self) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.n {
            let p = project(self.x[i] - self.grad[i], self.xl[i], self.xu[i]);
            v = v.max((self.x[i] - p).abs());
        }
        v
    }

    /// `V = ||g - P(g + y/rho)||_inf` at the current `g`.
    pub(super) fn v_measure(&self, y: &[f64], rho: f64) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.m {
            let s = self.g[i] + y[i] / rho;
            v = v.max((self.g[i] - project(s, self.gl[i], self.gu[i])).abs());
        }
        v
    }

    /// Stationarity of the infeasibility `1/2 ||g - P(g)||^2` over the bounds,
    /// relative: `||x - P(x - J^T r)|| / (||r|| max(1, ||J||_max))`.
    pub(super) fn infeasibility_stationarity(&mut self) -> f64 {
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
    pub(super) fn s_d(&self, y: &[f64]) -> f64 {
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

/// The pattern of `H_L` in a [`SpSym`]: its structure `hs` (plus the
/// diagonal), or, for the eigenvalue modification (`eigen`), every entry
/// of each connected block of it; with the blocks and, per block, the
/// position in the pattern of each of its `k x k` entries (row-major).
/// No blocks when off or when a block has more than [`EIGEN_BLOCK_MAX`]
/// variables.
fn hl_pattern(n: usize, hs: &Sparsity, eigen: bool) -> (Vec<Vec<usize>>, SpSym, Vec<Vec<usize>>) {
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
    (eig_blocks, hl, eig_pos)
}

/// The rows' distinct column sets (sorted, duplicates merged), the set of
/// each row and, per Jacobian entry of a row, the slot of its column in
/// the set.
fn row_sets(rows: &[Vec<(usize, usize)>]) -> (Vec<Vec<usize>>, Vec<usize>, Vec<Vec<usize>>) {
    let m = rows.len();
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
    (set_cols, row_set, row_slot)
}

/// The generalized Hessian's pattern, the position in it of each entry of
/// `hl` and of each column set's clique ([`generalized_pattern`]).
type GeneralizedPattern = (SpSym, Vec<usize>, Vec<Vec<u32>>);

/// The generalized Hessian's pattern (`H_L`'s, the clique of every column
/// set, the diagonal), the position in it of each entry of `hl` and of
/// each set's upper-triangle clique.
fn generalized_pattern(
    n: usize,
    hl: &SpSym,
    set_cols: &[Vec<usize>],
) -> Result<GeneralizedPattern, SolverError> {
    let mut pat: Vec<(usize, usize)> = (0..n)
        .flat_map(|c| (hl.col_ptr[c]..hl.col_ptr[c + 1]).map(move |p| (p, c)))
        .map(|(p, c)| (hl.row_idx[p], c))
        .collect();
    for cols in set_cols {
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
    Ok((mm, hl_in_mm, set_pos))
}
