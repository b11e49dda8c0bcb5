//! The Hessian model of one SQP iteration: the exact Hessian of the
//! Lagrangian made positive definite, dense or sparse.
//!
//! 1. The exact Hessian if its Cholesky succeeds.
//! 2. Dense path, by default (option `hessian_modification = eigen`): its
//!    eigenvalues below `1e-8` of the largest diagonal raised to their
//!    absolute value per connected block ([`crate::dense::modify_eigen`]):
//!    the directions of positive curvature keep the exact Hessian, so the
//!    QP step is Newton's on them. Near feasibility
//!    (option `convexify_max_viol`, `convexify`), where the active set
//!    has settled, the blocks that are not positive definite first get
//!    `rho J_A'J_A` from their own rows of `A`
//!    ([`crate::dense::convexify_blocks`]). With
//!    `hessian_modification = reduced` the blocks near feasibility get
//!    instead the smallest positive semidefinite term in the range of
//!    their active rows' gradients that makes them positive definite
//!    ([`crate::dense::modify_reduced`]): the reduced Hessian on the
//!    rows' null space stays exact where it is positive definite, with no
//!    `rho` to find (none works where the active rows of neighbouring
//!    samples are nearly dependent).
//! 3. Otherwise (`hessian_modification = shift`, and always on the sparse
//!    path; option `convexify`) `H + rho J_A'J_A` for increasing `rho`,
//!    with `A` the equality rows, the rows and bounds with a nonzero
//!    multiplier and the fixed variables: on the affine set
//!    `J_A d = const` this adds a constant to the QP objective, so when the
//!    active set is right the step is the Newton step of the original QP
//!    (fast local convergence where only the reduced Hessian is positive
//!    definite, what Ipopt's inertia test checks); the multipliers are
//!    corrected afterwards ([`SqpRun::unshift_multipliers`]).
//! 4. Otherwise `H + delta I` with Ipopt's schedule for `delta` (Waechter
//!    and Biegler 2006, section 3.1), the bracket then narrowed
//!    geometrically.
//!
//! Steps 3 and 4 are one regularizer ([`regularize`]) over the values of
//! either format, with the positive-definiteness test (dense or sparse
//! Cholesky) passed in.

use super::qp::QpSol;
use super::rows::is_eq;
use super::SqpRun;
use crate::dense::Cholesky;
use crate::eval::{all_finite, norm_inf};
use crate::sparse::{SpSym, SparseChol};

/// Cholesky of the dense symmetric `a + delta I` (row-major, `n x n`). Success
/// needs every pivot above `min_pivot`.
pub(super) fn cholesky_ok(
    a: &[f64],
    n: usize,
    delta: f64,
    min_pivot: f64,
    work: &mut Cholesky,
) -> bool {
    if work.dim() != n {
        *work = Cholesky::new(n);
    }
    work.factor(a, delta, min_pivot)
}

/// The positive definite Hessian model of one iteration: dense (row-major)
/// or sparse (upper triangle).
pub(super) enum Model {
    Dense(Vec<f64>),
    Sparse(SpSym),
}

impl Default for Model {
    fn default() -> Self {
        Model::Dense(Vec::new())
    }
}

impl Model {
    /// `d' H d`.
    pub(super) fn quad(&self, d: &[f64]) -> f64 {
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
    pub(super) fn diag_max(&self, n: usize) -> f64 {
        match self {
            Model::Dense(h) => (0..n).map(|i| h[i * n + i].abs()).fold(0.0f64, f64::max),
            Model::Sparse(h) => h.diag_max(),
        }
    }
    pub(super) fn shift(&mut self, n: usize, delta: f64) {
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

/// How the Hessian model was made positive definite.
pub(super) enum Reg {
    /// Not needed (or BFGS).
    None,
    /// `H + delta I`.
    Delta(f64),
    /// Eigenvalues raised, by at most `added`
    /// ([`crate::dense::modify_eigen`]).
    Eigen { added: f64 },
    /// The exact reduced Hessian kept on the null space of the rows
    /// `rows` (the normals of `parts`) and the unit variables of `parts`,
    /// eigenvalues raised by at most `added`
    /// ([`crate::dense::modify_reduced`]).
    Reduced {
        parts: Vec<crate::dense::ReducedPart>,
        rows: Vec<usize>,
        added: f64,
    },
    /// `H + rho (J_A'J_A + sum_{j in V} e_j e_j') + delta I`.
    Convex {
        rho: f64,
        rows: Vec<usize>,
        vars: Vec<usize>,
        delta: f64,
    },
}

impl Reg {
    /// The iteration table's `lg(rg)` column: `-`, `log10 delta`, `e` and
    /// the eigenvalue raise, `c` and `rho` (or `delta` then `c`).
    pub(super) fn label(&self) -> String {
        match self {
            Reg::None => "-".to_string(),
            Reg::Delta(d) => format!("{:.1}", d.log10()),
            Reg::Eigen { added, .. } => format!("e{:.1}", added.log10()),
            Reg::Reduced { added, .. } => format!("r{:.1}", added.log10()),
            Reg::Convex { rho, delta, .. } => {
                if *delta > 0.0 {
                    format!("{:.1}c", delta.log10())
                } else {
                    format!("c{:.1}", rho.log10())
                }
            }
        }
    }
}

/// The outcome of [`regularize`]: the convexification weight kept (if
/// any) and the diagonal shift still to add (0: none).
struct Shifted {
    rho: Option<f64>,
    delta: f64,
}

/// Steps 3 and 4 of the module docs on the values `vals` of either format:
/// with `convex = Some((mm, scale))` (the values of `J_A'J_A + I_V` on the
/// same pattern, and `max diag H / max diag mm`) first `vals + rho mm` for
/// `rho = scale * 10^k`, `k = -2..6`, the first positive definite one
/// taken; else `rho = 100 scale` is kept and the smallest `delta` of
/// Ipopt's schedule (from `delta_last`: 1e-4 x100, or `delta_last / 3`
/// x8) for which `pd(vals, delta)` holds, narrowed by four bisections of
/// its bracket in the logarithm. The shift itself is the caller's to add.
fn regularize(
    vals: &mut [f64],
    convex: Option<(&[f64], f64)>,
    delta_last: f64,
    mut pd: impl FnMut(&[f64], f64) -> bool,
) -> Result<Shifted, String> {
    let mut rho = None;
    if let Some((mm, scale)) = convex {
        let mut trial = vec![0.0; vals.len()];
        for k in -2..=6 {
            let r = scale * 10f64.powi(k);
            for p in 0..trial.len() {
                trial[p] = vals[p] + r * mm[p];
            }
            if pd(&trial, 0.0) {
                vals.copy_from_slice(&trial);
                return Ok(Shifted {
                    rho: Some(r),
                    delta: 0.0,
                });
            }
        }
        // The reduced Hessian is not positive definite (or the active set
        // is off): keep a moderate rho, so that the shift below only has
        // to fix the curvature left in the null space of the active
        // gradients (what Ipopt's inertia correction fixes), not the
        // curvature along directions the active rows pin down anyway.
        let r = scale * 100.0;
        for p in 0..mm.len() {
            vals[p] += r * mm[p];
        }
        rho = Some(r);
    }
    let (mut delta, grow) = if delta_last == 0.0 {
        (1e-4, 100.0)
    } else {
        ((delta_last / 3.0).max(1e-20), 8.0)
    };
    let mut failed = 0.0;
    loop {
        if pd(vals, delta) {
            break;
        }
        failed = delta;
        delta *= grow;
        if delta > 1e40 {
            return Err("inertia correction failed (delta > 1e40)".into());
        }
    }
    // Narrow the bracket (failed, delta] geometrically: the factor 8 or 100
    // of the schedule would otherwise overshoot the smallest working shift
    // by up to that factor.
    if failed > 0.0 {
        for _ in 0..4 {
            let mid = (failed * delta).sqrt();
            if pd(vals, mid) {
                delta = mid;
            } else {
                failed = mid;
            }
        }
    }
    Ok(Shifted { rho, delta })
}

impl SqpRun<'_> {
    /// The exact Hessian model of this iteration (sparse or dense, made
    /// positive definite; for BFGS the quasi-Newton matrix), shifted
    /// further after `qp_retry` failed QPs.
    pub(super) fn hessian_model(
        &mut self,
        state: &mut super::ModelState,
        qp_retry: usize,
    ) -> Result<Reg, String> {
        if let Some(quasi) = &state.quasi {
            state.h = Model::Dense(quasi.b.clone());
            self.qp.tail_dense = None;
            return Ok(Reg::None);
        }
        let (model, r) = if state.sparse {
            self.exact_hessian_sparse()
                .map(|(h, r)| (Model::Sparse(h), r))?
        } else {
            let mut hd = match std::mem::take(&mut state.h) {
                Model::Dense(v) => v,
                Model::Sparse(_) => Vec::new(),
            };
            let r = self.exact_hessian(&mut hd, &mut state.work)?;
            (Model::Dense(hd), r)
        };
        state.h = model;
        if qp_retry > 0 {
            let hmax = state.h.diag_max(self.n);
            let delta = 1e-4 * hmax.max(1.0) * 100f64.powi(qp_retry as i32 - 1);
            state.h.shift(self.n, delta);
        }
        if !matches!(r, Reg::None) {
            self.emit(super::observe::Event::HessianModified);
        }
        self.qp.tail_dense = match &state.h {
            Model::Sparse(hs) if self.qp.exact_tail => Some(Model::Dense(hs.to_dense())),
            _ => None,
        };
        Ok(r)
    }

    /// The Hessian of the Lagrangian's values at the current iterate.
    fn hessian_values(&mut self) -> Result<Vec<f64>, String> {
        let hs = self.nlp.hessian_structure();
        let mut vals = vec![0.0; hs.rows.len()];
        self.ev.hessian(&self.x, &self.lambda, &mut vals);
        if !all_finite(&vals) {
            return Err("Hessian of the Lagrangian is not finite".into());
        }
        Ok(vals)
    }

    /// The dense Hessian model (steps 1-4 of the module docs) in `hbuf`.
    fn exact_hessian(&mut self, hbuf: &mut Vec<f64>, work: &mut Cholesky) -> Result<Reg, String> {
        let n = self.n;
        let hs = self.nlp.hessian_structure();
        let vals = self.hessian_values()?;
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
            return Ok(self.eigen_model(hbuf, hmax, min_pivot));
        }
        let (rows, vars) = if self.opts.convexify {
            self.convexify_set()
        } else {
            (Vec::new(), Vec::new())
        };
        let mut mm = Vec::new();
        if !rows.is_empty() || !vars.is_empty() {
            mm = vec![0.0; n * n];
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
        }
        let mmax = (0..n).map(|i| mm.get(i * n + i).copied().unwrap_or(0.0));
        let convex = convex_scale(mmax.fold(0.0f64, f64::max), hmax).map(|s| (&mm[..], s));
        let shifted = regularize(hbuf, convex, self.delta_last, |v, delta| {
            cholesky_ok(v, n, delta, min_pivot, work)
        })?;
        if shifted.delta > 0.0 {
            for i in 0..n {
                hbuf[i * n + i] += shifted.delta;
            }
        }
        Ok(self.reg_of(shifted, rows, vars))
    }

    /// Step 2 of the module docs on the dense `hbuf` (not positive
    /// definite): near feasibility `rho J_A'J_A` on the failing blocks,
    /// else (or where that fails) the eigenvalue modification.
    fn eigen_model(&self, hbuf: &mut [f64], hmax: f64, min_pivot: f64) -> Reg {
        let n = self.n;
        // (a floor of 1e-6 or more of the largest diagonal raised true
        // small curvatures too; see docs/solvers.md)
        let floor = 1e-8 * hmax.max(1.0);
        if self.opts.convexify && self.viol_l1(&self.c) <= self.opts.convexify_max_viol {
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
            if self.opts.reduced {
                if let Some(reg) =
                    self.reduced_model(hbuf, (floor, min_pivot), &normals, rows, &vars)
                {
                    return reg;
                }
            } else if let Some((rho, used, uvars)) =
                crate::dense::convexify_blocks(hbuf, n, min_pivot, &normals, &vars)
            {
                return Reg::Convex {
                    rho,
                    rows: used.into_iter().map(|r| rows[r]).collect(),
                    vars: uvars,
                    delta: 0.0,
                };
            }
        }
        let (_, added) = crate::dense::modify_eigen(hbuf, n, floor);
        Reg::Eigen { added }
    }

    /// `hessian_modification = reduced` on `hbuf`: the modification of
    /// [`crate::dense::modify_reduced`] over the active `normals` (of the
    /// rows `rows`) and bound variables `vars`, checked by a Cholesky;
    /// `None` (with `hbuf` unchanged) where it fails.
    fn reduced_model(
        &self,
        hbuf: &mut [f64],
        (floor, min_pivot): (f64, f64),
        normals: &[(Vec<usize>, Vec<f64>)],
        rows: Vec<usize>,
        vars: &[usize],
    ) -> Option<Reg> {
        let n = self.n;
        let mut h = hbuf.to_vec();
        let (parts, added) =
            crate::dense::modify_reduced(&mut h, n, floor, min_pivot, normals, vars)?;
        if !Cholesky::new(n).factor(&h, 0.0, min_pivot) {
            return None;
        }
        hbuf.copy_from_slice(&h);
        let null_modified = parts.iter().any(|p| p.null_modified);
        self.emit(super::observe::Event::ReducedHessian { null_modified });
        Some(Reg::Reduced { parts, rows, added })
    }

    /// The [`Reg`] of a [`regularize`] result, remembering its shift for
    /// the next iteration's schedule.
    fn reg_of(&mut self, s: Shifted, rows: Vec<usize>, vars: Vec<usize>) -> Reg {
        if s.rho.is_none() || s.delta > 0.0 {
            self.delta_last = s.delta;
        }
        match s.rho {
            Some(rho) => Reg::Convex {
                rho,
                rows,
                vars,
                delta: s.delta,
            },
            None => Reg::Delta(s.delta),
        }
    }

    /// The rows and variables whose gradients the convexification adds
    /// (`rho J_A'J_A + rho I_V`): equalities and fixed variables, and sides
    /// with a multiplier (adding the weakly active sides too was measured
    /// worse, docs/solvers.md).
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

    /// The sparse Hessian model: steps 1, 3 and 4 of the module docs on
    /// the numerical nonzeros of the Hessian of the Lagrangian (rows
    /// without a multiplier add nothing, so the pattern is block diagonal
    /// per aircraft plus the pairs with active separation rows), each
    /// positive-definiteness test a sparse Cholesky of one symbolic
    /// analysis.
    fn exact_hessian_sparse(&mut self) -> Result<(SpSym, Reg), String> {
        let n = self.n;
        let hs = self.nlp.hessian_structure();
        let vals = self.hessian_values()?;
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
        let pd = |chol: &mut SparseChol, v: &[f64], delta: f64, diag: &[usize]| -> bool {
            let mut t = v.to_vec();
            for &p in diag {
                t[p] += delta - min_eig;
            }
            chol.factor(&t)
        };
        let diag_of = |h: &SpSym| -> Vec<usize> { (0..n).map(|j| h.diag_pos(j)).collect() };
        let mut chol = SparseChol::analyze(&h)?;
        if pd(&mut chol, &h.val, 0.0, &diag_of(&h)) {
            return Ok((h, Reg::None));
        }
        let (rows, vars) = if self.opts.convexify {
            self.convexify_set()
        } else {
            (Vec::new(), Vec::new())
        };
        let mut mm = Vec::new();
        if !rows.is_empty() || !vars.is_empty() {
            let (u, m) = self.convexified_pattern(&h, &rows, &vars);
            (h, mm) = (u, m);
            chol = SparseChol::analyze(&h)?;
        }
        let mmax = (0..n).map(|j| mm.get(h.diag_pos(j)).copied().unwrap_or(0.0));
        let convex = convex_scale(mmax.fold(0.0f64, f64::max), hmax).map(|s| (&mm[..], s));
        let diag = diag_of(&h);
        let shifted = regularize(&mut h.val, convex, self.delta_last, |v, delta| {
            pd(&mut chol, v, delta, &diag)
        })?;
        if shifted.delta > 0.0 {
            h.shift(shifted.delta);
        }
        let reg = self.reg_of(shifted, rows, vars);
        Ok((h, reg))
    }

    /// The pattern of `h` united with that of `J_A'J_A` (rows `rows`),
    /// with `h`'s values, and the values of `J_A'J_A + I_V` on it.
    fn convexified_pattern(&self, h: &SpSym, rows: &[usize], vars: &[usize]) -> (SpSym, Vec<f64>) {
        let n = self.n;
        let csr = &self.csr;
        let mut entries: Vec<(usize, usize)> = Vec::new();
        for c in 0..n {
            for p in h.col_ptr[c]..h.col_ptr[c + 1] {
                entries.push((h.row_idx[p], c));
            }
        }
        for &i in rows {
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
        for &i in rows {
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
        for &j in vars {
            mm[u.diag_pos(j)] += 1.0;
        }
        (u, mm)
    }

    /// Undo the shift of the multipliers caused by the added `rho J_A'J_A`
    /// term: `lambda_i += rho J_i d`, `z_j += rho d_j`, for the rows and
    /// bounds active at the QP solution only (on the active face the added
    /// term is constant).
    pub(super) fn unshift_multipliers(&self, reg: &Reg, sol: &mut QpSol) {
        if let Reg::Reduced { parts, rows, .. } = reg {
            self.unshift_reduced(parts, rows, sol);
            return;
        }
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
}

impl SqpRun<'_> {
    /// [`SqpRun::unshift_multipliers`] for [`Reg::Reduced`]: the
    /// least-squares multipliers of the added term
    /// ([`crate::dense::ReducedPart::correction`]) added to the rows and
    /// bounds active at the QP solution.
    fn unshift_reduced(
        &self,
        parts: &[crate::dense::ReducedPart],
        rows: &[usize],
        sol: &mut QpSol,
    ) {
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let near = |v: f64, b: f64| b.is_finite() && (v - b).abs() <= 1e-8 * (1.0 + b.abs());
        for part in parts {
            let gd = part.correction(&sol.d);
            let at = |j: usize| part.local(j).map_or(0.0, |l| gd[l]);
            for &r in &part.normals {
                let i = rows[r];
                let (mut dot, mut s2) = (0.0, 0.0);
                for p in self.csr.ptr[i]..self.csr.ptr[i + 1] {
                    let v = self.jac[self.csr.src[p]];
                    dot += v * at(self.csr.col[p]);
                    s2 += v * v;
                }
                let ci = self.c[i] + self.csr.row_dot(i, &self.jac, &sol.d);
                if s2 > 0.0 && (near(ci, gl[i]) || near(ci, gu[i])) {
                    sol.lambda[i] += dot / s2;
                }
            }
            for &j in &part.unit {
                let v = self.x[j] + sol.d[j];
                if near(v, xl[j]) || near(v, xu[j]) {
                    sol.z[j] += at(j);
                }
            }
        }
    }
}

/// `max diag H / max diag (J_A'J_A + I_V)` when the latter is positive
/// (else no convexification).
fn convex_scale(mmax: f64, hmax: f64) -> Option<f64> {
    (mmax > 0.0).then(|| hmax.max(1e-8) / mmax)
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
    fn the_shift_schedule_finds_the_smallest_working_shift() {
        // eigenvalues -1 and 3: shifts above 1 work; from 1e-4 x100 the
        // schedule brackets (1e-2, 1] and narrows it to within a factor
        // 100^(1/16) of 1
        let mut h = vec![1.0, 2.0, 2.0, 1.0];
        let mut work = Cholesky::new(2);
        let s = regularize(&mut h, None, 0.0, |v, d| {
            cholesky_ok(v, 2, d, 1e-12, &mut work)
        })
        .unwrap();
        assert!(s.rho.is_none());
        assert!(s.delta > 1.0 && s.delta < 1.34, "{}", s.delta);
        // convexification along the null direction of [[1,2],[2,1]]'s
        // negative eigenvector: mm = v v' with v = (1, -1)
        let mut h = vec![1.0, 2.0, 2.0, 1.0];
        let mm = [1.0, -1.0, -1.0, 1.0];
        let s = regularize(&mut h, Some((&mm, 1.0)), 0.0, |v, d| {
            cholesky_ok(v, 2, d, 1e-12, &mut work)
        })
        .unwrap();
        assert_eq!((s.rho, s.delta), (Some(1.0), 0.0));
        assert_eq!(h, [2.0, 1.0, 1.0, 2.0]);
    }
}
