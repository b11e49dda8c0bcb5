//! Dense dual active-set QP solver (Goldfarb-Idnani) for the SQP subproblem.
//!
//! Solves
//!
//! ```text
//! min 1/2 d'Hd + g'd   s.t.  lo_i <= a_i'd <= hi_i  (sparse rows a_i),
//!                            dl_j <= d_j <= du_j
//! ```
//!
//! with `H` symmetric positive definite and dense (the SQP's `n` is a few
//! hundred at most). The method starts at the unconstrained minimum
//! `-H^{-1} g` and adds violated constraints one at a time, dropping those
//! whose multiplier would turn negative; every iterate is dual feasible, so
//! at the end the primal is feasible and the QP is solved exactly. It keeps
//! `J = L^{-T} Q` and the upper triangular `R` of the active normals
//! (`H = L L'`), updated with Givens rotations: one constraint change costs
//! `O(n^2)`, and a row that never becomes violated costs one sparse dot
//! product per change. This is what makes the SQP cheap on the trajectory
//! problems, where thousands of rows (collision, obstacles) are inactive.
//!
//! Reference: D. Goldfarb and A. Idnani, "A numerically stable dual method
//! for solving strictly convex quadratic programs", Math. Programming 27
//! (1983) 1-33.

// Dense index-coupled loops (J, R, multipliers) read clearer with indices.
#![allow(clippy::needless_range_loop)]

use crate::dense::Cholesky;
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::{Accum, Mat, MatMut, MatRef, Par};

/// The rows: entry `k` of row `i` (`k` in `ptr[i]..ptr[i+1]`) is
/// `val[src[k]]` in column `col[k]`; `lo`/`hi` bound `a_i'd`.
pub struct Rows<'a> {
    pub ptr: &'a [usize],
    pub col: &'a [usize],
    pub src: &'a [usize],
    pub val: &'a [f64],
    pub lo: &'a [f64],
    pub hi: &'a [f64],
}

impl Rows<'_> {
    fn len(&self) -> usize {
        self.lo.len()
    }
    /// `a_i'x`.
    pub fn dot(&self, i: usize, x: &[f64]) -> f64 {
        let mut s = 0.0;
        for k in self.ptr[i]..self.ptr[i + 1] {
            s += self.val[self.src[k]] * x[self.col[k]];
        }
        s
    }
    fn norm2(&self, i: usize) -> f64 {
        let mut s = 0.0;
        for k in self.ptr[i]..self.ptr[i + 1] {
            let v = self.val[self.src[k]];
            s += v * v;
        }
        s.sqrt()
    }
}

/// Solution of [`solve`]. Multipliers follow the SQP's convention
/// `H d + g + A' lambda + z = 0`: positive at an upper bound, negative at a
/// lower bound, zero for inactive rows.
#[derive(Clone, Debug)]
pub struct DualQpSol {
    pub d: Vec<f64>,
    pub lambda: Vec<f64>,
    pub z: Vec<f64>,
    /// Constraint additions and deletions.
    pub iterations: u32,
    /// The active inequalities at the solution, in the order they were
    /// added (the `warm` argument of the next [`solve`]).
    pub active: Vec<Con>,
}

/// Why [`solve`] gave up.
#[derive(Clone, Debug, PartialEq)]
pub enum DualQpError {
    /// `H` is not numerically positive definite.
    NotConvex,
    /// The constraints admit no point (or are numerically dependent at the
    /// solution).
    Infeasible,
    /// Too many active-set changes (cycling on degenerate constraints).
    IterationLimit,
    /// Non-finite data.
    NonFinite,
}

/// Violated constraints kept from one scan over all rows.
const CANDIDATES: usize = 1024;

/// One constraint of the active set: `sign * a'd >= b`. [`DualQpSol`]
/// lists the active inequalities; passed back to [`solve`] they warm-start
/// the next QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Con {
    /// Row `i`, sign +1 (lower side) or -1 (upper side).
    Row(usize, f64),
    /// Variable `j`, sign +1 (lower bound) or -1 (upper bound).
    Var(usize, f64),
}

struct Work<'a> {
    n: usize,
    rows: &'a Rows<'a>,
    /// `J`, column-major `n x n`.
    j: Vec<f64>,
    /// `R`, column-major `n x n`; only the leading `q x q` upper triangle is
    /// meaningful.
    r: Vec<f64>,
    /// Active constraints, their multipliers, whether equality.
    act: Vec<Con>,
    u: Vec<f64>,
    eq: Vec<bool>,
    /// `J_2 v` of the last addition (kept to reuse its allocation).
    scratch: Vec<f64>,
    /// `-beta v` of the last addition (the same).
    vbuf: Vec<f64>,
    /// Whether row `i` / variable `j` has a side in the active set.
    in_row: Vec<bool>,
    in_var: Vec<bool>,
}

impl Work<'_> {
    fn q(&self) -> usize {
        self.act.len()
    }

    /// `out = J' n_c`.
    fn jt_normal(&self, c: Con, out: &mut [f64]) {
        let n = self.n;
        match c {
            Con::Row(i, s) => {
                // out_k = s * sum_p v_p J[col_p, k]: column by column of J
                // (contiguous), the row's few entries gathered in each
                let (p0, p1) = (self.rows.ptr[i], self.rows.ptr[i + 1]);
                let (col, src, val) = (
                    &self.rows.col[p0..p1],
                    &self.rows.src[p0..p1],
                    self.rows.val,
                );
                for (o, jk) in out.iter_mut().zip(self.j.chunks_exact(n)) {
                    let mut acc = 0.0;
                    for (&c, &e) in col.iter().zip(src) {
                        acc += val[e] * jk[c];
                    }
                    *o = s * acc;
                }
            }
            Con::Var(jv, s) => {
                for (k, o) in out.iter_mut().enumerate() {
                    *o = s * self.j[k * n + jv];
                }
            }
        }
    }

    fn normal_dot(&self, c: Con, x: &[f64]) -> f64 {
        match c {
            Con::Row(i, s) => s * self.rows.dot(i, x),
            Con::Var(j, s) => s * x[j],
        }
    }

    fn rotate_cols_j(&mut self, a: usize, b: usize, c: f64, s: f64) {
        let n = self.n;
        let (lo, hi) = self.j.split_at_mut(b * n);
        let ja = &mut lo[a * n..a * n + n];
        let jb = &mut hi[..n];
        for (x, y) in ja.iter_mut().zip(jb.iter_mut()) {
            let (p, q) = (*x, *y);
            *x = c * p + s * q;
            *y = -s * p + c * q;
        }
    }

    /// Add `c` to the active set, with `d = J' n_c` (consumed) and
    /// `z = J_2 d_2` from [`step_dirs`]. One Householder reflection `P` of
    /// the trailing columns maps `d_2` to `alpha e_1`: `J_2 <- J_2 P`, a
    /// rank-one update, with `J_2 v = z - alpha J_q` already known.
    fn add(&mut self, c: Con, u: f64, eq: bool, d: &mut [f64], z: &[f64]) -> bool {
        let n = self.n;
        let q = self.q();
        let sigma = d[q..].iter().map(|v| v * v).sum::<f64>().sqrt();
        let scale = d[..q].iter().fold(sigma, |m, v| m.max(v.abs()));
        if sigma <= 1e-13 * scale.max(1e-300) {
            return false;
        }
        let alpha = if d[q] > 0.0 { -sigma } else { sigma };
        // v = d_2 - alpha e_1, v'v = 2 sigma (sigma + |d_q|)
        let v0 = d[q] - alpha;
        let beta = 1.0 / (sigma * (sigma + d[q].abs()));
        let mut wv = std::mem::take(&mut self.scratch);
        wv.clear();
        wv.extend(
            z.iter()
                .zip(&self.j[q * n..q * n + n])
                .map(|(zi, ji)| zi - alpha * ji),
        );
        // J_2 <- J_2 - w (beta v)' (a rank-one update of the trailing
        // columns)
        let v = &mut self.vbuf;
        v.clear();
        v.push(-beta * v0);
        v.extend(d[q + 1..].iter().map(|dk| -beta * dk));
        matmul(
            MatMut::from_column_major_slice_mut(&mut self.j[q * n..], n, n - q),
            Accum::Add,
            MatRef::from_column_major_slice(&wv, n, 1),
            MatRef::from_row_major_slice(v, 1, n - q),
            1.0,
            Par::Seq,
        );
        self.scratch = wv;
        d[q] = alpha;
        self.r[q * n..q * n + q + 1].copy_from_slice(&d[..=q]);
        self.act.push(c);
        self.u.push(u);
        self.eq.push(eq);
        self.mark(c, true);
        true
    }

    fn mark(&mut self, c: Con, on: bool) {
        match c {
            Con::Row(i, _) => self.in_row[i] = on,
            Con::Var(j, _) => self.in_var[j] = on,
        }
    }

    fn is_active(&self, c: Con) -> bool {
        match c {
            Con::Row(i, _) => self.in_row[i],
            Con::Var(j, _) => self.in_var[j],
        }
    }

    /// Remove the active constraint at position `k`; `jtv` (empty, or
    /// `J' v` for some `v`) is kept equal to `J' v` through the rotations.
    fn drop(&mut self, k: usize, jtv: &mut [f64]) {
        let n = self.n;
        let q = self.q();
        // remove column k of R (shift the later columns left)
        for col in k..q - 1 {
            let (dst, src) = (col * n, (col + 1) * n);
            self.r.copy_within(src..src + col + 2, dst);
        }
        for col in k..q - 1 {
            // zero R[col+1, col] by rotating rows col, col+1
            let a = self.r[col * n + col];
            let b = self.r[col * n + col + 1];
            if b != 0.0 {
                let h = (a * a + b * b).sqrt();
                let (cs, sn) = (a / h, b / h);
                for l in col..q - 1 {
                    let (p, t) = (self.r[l * n + col], self.r[l * n + col + 1]);
                    self.r[l * n + col] = cs * p + sn * t;
                    self.r[l * n + col + 1] = -sn * p + cs * t;
                }
                self.r[col * n + col + 1] = 0.0;
                self.rotate_cols_j(col, col + 1, cs, sn);
                if !jtv.is_empty() {
                    let (p, t) = (jtv[col], jtv[col + 1]);
                    jtv[col] = cs * p + sn * t;
                    jtv[col + 1] = -sn * p + cs * t;
                }
            }
        }
        let c = self.act.remove(k);
        self.u.remove(k);
        self.eq.remove(k);
        self.mark(c, false);
    }
}

/// Solve the QP. `h` is the dense row-major `n x n` Hessian, `dl`/`du` the
/// bounds of `d` (infinite where absent; `dl_j == du_j` fixes `d_j`).
///
/// `warm` (possibly empty) is a guess of the active inequalities, e.g. the
/// [`DualQpSol::active`] of the previous SQP iteration's QP. They are made
/// active first (the minimizer on their face, multipliers of either sign),
/// the one with the most negative multiplier is dropped until the point is
/// dual feasible, and the method goes on from there: the solution is the
/// same QP's, and when the guess is close it saves the additions and
/// deletions a cold start makes on its way from the unconstrained minimum.
pub fn solve(
    h: &[f64],
    g: &[f64],
    rows: &Rows<'_>,
    dl: &[f64],
    du: &[f64],
    warm: &[Con],
) -> Result<DualQpSol, DualQpError> {
    solve_probed(h, g, rows, dl, du, warm, &[]).map(|(sol, _, _)| sol)
}

/// Whether the QP's data are usable: `h`, `g` and the rows' values finite,
/// no bound NaN (infinite bounds are absent sides).
///
/// Only the values the rows read are checked: `rows.val` is the whole
/// Jacobian's value array, and a block of [`crate::block_qp`] reads a
/// small part of it. Checking all of it in every block solve took 17 % of
/// a 32-aircraft solve within reach at N_c = 200 (797 330 values, 32
/// blocks, up to 200 dual Newton steps per QP; perf, one run).
pub(crate) fn finite_data(h: &[f64], g: &[f64], rows: &Rows<'_>, dl: &[f64], du: &[f64]) -> bool {
    let read = &rows.src[..rows.ptr[rows.len()]];
    h.iter().chain(g).all(|v| v.is_finite())
        && read.iter().all(|&k| rows.val[k].is_finite())
        && !rows
            .lo
            .iter()
            .chain(rows.hi)
            .chain(dl)
            .chain(du)
            .any(|v| v.is_nan())
}

/// A sparse vector `a` (columns and values) whose image `J_2' a` under the
/// final factorization [`solve_probed`] returns.
#[derive(Clone, Debug, Default)]
pub struct Probe {
    pub cols: Vec<usize>,
    pub vals: Vec<f64>,
}

/// [`solve`], and for each probe `a` the vector `J' a` at the solution
/// (`J = L^{-T} Q`, `J J' = H^{-1}`), whose last `n - q` entries (`q` the
/// active constraints, equalities included) are `J_2' a`: with `M = J_2
/// J_2'` the inverse of `H` on the null space of the active normals, the
/// solution moves by `-M a t` when `t a` is added to `g` and the active set
/// stays, so `(J_2' a)'(J_2' b) = a' M b` is the sensitivity
/// [`crate::block_qp`] needs for its coupling rows, and `|J' a|^2 = a'
/// H^{-1} a` bounds it.
pub fn solve_probed(
    h: &[f64],
    g: &[f64],
    rows: &Rows<'_>,
    dl: &[f64],
    du: &[f64],
    warm: &[Con],
    probes: &[Probe],
) -> Result<(DualQpSol, Vec<Vec<f64>>, usize), DualQpError> {
    let n = g.len();
    let m = rows.len();
    if !finite_data(h, g, rows, dl, du) {
        return Err(DualQpError::NonFinite);
    }
    // H = L L', J = L^{-T} (column k of J is row k of L^{-1}).
    let hmax = (0..n).map(|i| h[i * n + i].abs()).fold(0.0f64, f64::max);
    let mut chol = Cholesky::new(n);
    if !chol.factor(h, 0.0, 1e-14 * hmax.max(1e-300)) {
        return Err(DualQpError::NotConvex);
    }
    let mut linv = Mat::<f64>::zeros(n, n);
    invert_lower_triangular(linv.as_mut(), chol.l.as_ref(), Par::Seq);
    let mut jm = vec![0.0; n * n];
    for k in 0..n {
        for i in 0..=k {
            jm[k * n + i] = linv[(k, i)];
        }
    }
    // x = -H^{-1} g = -J J' g
    let mut x = vec![0.0; n];
    {
        let mut jtg = vec![0.0; n];
        for k in 0..n {
            jtg[k] = jm[k * n..k * n + n].iter().zip(g).map(|(a, b)| a * b).sum();
        }
        for k in 0..n {
            let c = -jtg[k];
            for (xi, jk) in x.iter_mut().zip(&jm[k * n..k * n + n]) {
                *xi += c * jk;
            }
        }
    }
    let mut w = Work {
        n,
        rows,
        j: jm,
        r: vec![0.0; n * n],
        act: Vec::new(),
        u: Vec::new(),
        eq: Vec::new(),
        scratch: Vec::with_capacity(n),
        vbuf: Vec::with_capacity(n),
        in_row: vec![false; m],
        in_var: vec![false; n],
    };
    let norms: Vec<f64> = (0..m).map(|i| rows.norm2(i)).collect();
    let mut d = vec![0.0; n];
    let mut z = vec![0.0; n];
    let mut rdir = vec![0.0; n];
    let mut iterations = 0u32;
    let limit = 20 * (n + m) as u32 + 100;
    let mut cand: Vec<Con> = Vec::new();
    let mut scan: Vec<(f64, Con)> = Vec::new();

    // Right-hand side of `sign * a'd >= b`.
    let b_of = |c: Con| -> f64 {
        match c {
            Con::Row(i, s) => {
                if s > 0.0 {
                    rows.lo[i]
                } else {
                    -rows.hi[i]
                }
            }
            Con::Var(j, s) => {
                if s > 0.0 {
                    dl[j]
                } else {
                    -du[j]
                }
            }
        }
    };

    // Equalities first (rows with lo == hi, fixed variables).
    let mut eqs: Vec<Con> = Vec::new();
    for i in 0..m {
        if rows.lo[i] == rows.hi[i] && rows.lo[i].is_finite() {
            eqs.push(Con::Row(i, 1.0));
        }
    }
    for jv in 0..n {
        if dl[jv] == du[jv] && dl[jv].is_finite() {
            eqs.push(Con::Var(jv, 1.0));
        }
    }
    for c0 in eqs {
        let mut c = c0;
        let mut s = w.normal_dot(c, &x) - b_of(c);
        if s > 0.0 {
            c = match c {
                Con::Row(i, _) => Con::Row(i, -1.0),
                Con::Var(j, _) => Con::Var(j, -1.0),
            };
            s = -s;
        }
        w.jt_normal(c, &mut d);
        let q = w.q();
        let zn = step_dirs(&w, &d, &mut z, &mut rdir);
        let tol = 1e-12 * (1.0 + b_of(c).abs());
        if zn <= 1e-14 * d.iter().map(|v| v * v).sum::<f64>().max(1e-300) {
            // dependent on the equalities already active
            if s.abs() <= 1e-9 * (1.0 + b_of(c).abs()) {
                continue;
            }
            return Err(DualQpError::Infeasible);
        }
        let t = if s < -tol { -s / zn } else { 0.0 };
        for (xi, zi) in x.iter_mut().zip(&z) {
            *xi += t * zi;
        }
        for k in 0..q {
            w.u[k] -= t * rdir[k];
        }
        if !w.add(c, t, true, &mut d, &z) {
            return Err(DualQpError::Infeasible);
        }
        iterations += 1;
    }

    if !warm.is_empty() {
        iterations += warm_start(&mut w, warm, &b_of, &norms, g, &mut x);
    }

    loop {
        if iterations > limit {
            return Err(DualQpError::IterationLimit);
        }
        // Next violated inactive inequality: from the list of the last full
        // scan (most violated first, each re-checked at the current point),
        // or a new scan when the list is used up. Any violated constraint
        // is a valid choice of the method; the list saves a scan over all
        // rows per active-set change.
        let mut best = None;
        while let Some(c) = cand.pop() {
            let active = w.is_active(c);
            let s = w.normal_dot(c, &x) - b_of(c);
            if !active && s < -1e-11 * (1.0 + b_of(c).abs()) {
                best = Some((c, s));
                break;
            }
        }
        if best.is_none() {
            scan.clear();
            for i in 0..m {
                if w.in_row[i] || norms[i] == 0.0 {
                    continue;
                }
                let v = rows.dot(i, &x);
                let (lo, hi) = (rows.lo[i], rows.hi[i]);
                if v < lo - 1e-11 * (1.0 + lo.abs()) {
                    scan.push(((lo - v) / norms[i], Con::Row(i, 1.0)));
                } else if v > hi + 1e-11 * (1.0 + hi.abs()) {
                    scan.push(((v - hi) / norms[i], Con::Row(i, -1.0)));
                }
            }
            for jv in 0..n {
                if w.in_var[jv] {
                    continue;
                }
                let v = x[jv];
                if v < dl[jv] - 1e-11 * (1.0 + dl[jv].abs()) {
                    scan.push((dl[jv] - v, Con::Var(jv, 1.0)));
                } else if v > du[jv] + 1e-11 * (1.0 + du[jv].abs()) {
                    scan.push((v - du[jv], Con::Var(jv, -1.0)));
                }
            }
            // ascending violation (ties: stable by index), popped from the end
            scan.sort_by(|a, b| a.0.total_cmp(&b.0));
            let keep = scan.len().min(CANDIDATES);
            cand.extend(scan[scan.len() - keep..].iter().map(|e| e.1));
            if let Some(c) = cand.pop() {
                best = Some((c, w.normal_dot(c, &x) - b_of(c)));
            }
        }
        let Some((p, mut s_p)) = best else { break };
        // Step loop for p.
        let mut u_p = 0.0;
        loop {
            iterations += 1;
            if iterations > limit {
                return Err(DualQpError::IterationLimit);
            }
            w.jt_normal(p, &mut d);
            let q = w.q();
            let zn = step_dirs(&w, &d, &mut z, &mut rdir);
            // partial step: first inequality multiplier to reach zero
            let mut t1 = f64::INFINITY;
            let mut kdrop = usize::MAX;
            for k in 0..q {
                if !w.eq[k] && rdir[k] > 0.0 {
                    let t = w.u[k] / rdir[k];
                    if t < t1 {
                        t1 = t;
                        kdrop = k;
                    }
                }
            }
            let dn2 = d.iter().map(|v| v * v).sum::<f64>();
            let t2 = if zn > 1e-14 * dn2.max(1e-300) {
                -s_p / zn
            } else {
                f64::INFINITY
            };
            let t = t1.min(t2);
            if !t.is_finite() {
                return Err(DualQpError::Infeasible);
            }
            for k in 0..q {
                w.u[k] -= t * rdir[k];
            }
            u_p += t;
            if t2.is_finite() {
                for (xi, zi) in x.iter_mut().zip(&z) {
                    *xi += t * zi;
                }
            }
            if t2 <= t1 {
                if !w.add(p, u_p, false, &mut d, &z) {
                    return Err(DualQpError::Infeasible);
                }
                break;
            }
            // drop the blocking constraint and continue with p
            w.drop(kdrop, &mut []);
            // (stays negative but for roundoff: the partial step is shorter
            // than the full one)
            s_p = (w.normal_dot(p, &x) - b_of(p)).min(0.0);
        }
    }

    if x.iter().any(|v| !v.is_finite()) {
        return Err(DualQpError::NonFinite);
    }
    let mut lambda = vec![0.0; m];
    let mut zb = vec![0.0; n];
    for (k, c) in w.act.iter().enumerate() {
        match *c {
            Con::Row(i, s) => lambda[i] = -s * w.u[k],
            Con::Var(j, s) => zb[j] = -s * w.u[k],
        }
    }
    let active = (0..w.q()).filter(|&k| !w.eq[k]).map(|k| w.act[k]).collect();
    let q = w.q();
    let images = probes
        .iter()
        .map(|a| {
            w.j.chunks_exact(n)
                .map(|jk| a.cols.iter().zip(&a.vals).map(|(&c, v)| v * jk[c]).sum())
                .collect()
        })
        .collect();
    Ok((
        DualQpSol {
            d: x,
            lambda,
            z: zb,
            iterations,
            active,
        },
        images,
        q,
    ))
}

/// The warm start of [`solve`]: after the equalities, make the guessed
/// inequalities `warm` active all at once ([`add_block`]; skipping those
/// that no longer exist, repeat, are already active or are nearly
/// dependent on the active set), then drop the one with the most negative
/// multiplier and recompute the minimizer on the face of the rest, until no
/// multiplier is negative: the invariant of the method (the minimizer on
/// the active face, dual feasible). Returns the active-set changes made
/// (each guess added counts as one).
///
/// Adding the guesses one Householder update at a time cost `O(n^2)` each
/// at BLAS-2 speed, and at 16 aircraft (`n` = 976, about 600 guesses) it
/// was most of each QP. Tried and dropped: dropping every negative
/// multiplier at once and factoring the rest again (up to three rounds):
/// on 16 aircraft, N_c = 25, the main loop then added back 1000-1800
/// constraints per early QP and the solve went from 50 to 59 s.
fn warm_start(
    w: &mut Work<'_>,
    warm: &[Con],
    b_of: &dyn Fn(Con) -> f64,
    norms: &[f64],
    g: &[f64],
    x: &mut [f64],
) -> u32 {
    let n = w.n;
    let m = norms.len();
    let mut seen_row = vec![false; m];
    let mut seen_var = vec![false; n];
    let guess: Vec<Con> = warm
        .iter()
        .copied()
        .filter(|&c| {
            let fresh = match c {
                Con::Row(i, _) => {
                    i < m && norms[i] > 0.0 && !std::mem::replace(&mut seen_row[i], true)
                }
                Con::Var(j, _) => j < n && !std::mem::replace(&mut seen_var[j], true),
            };
            fresh && !w.is_active(c) && b_of(c).is_finite()
        })
        .collect();
    let mut changes = add_block(w, &guess) as u32;
    // the multipliers on each face from J'g, which the drops rotate along
    // with J (O(q^2) per drop); the minimizer itself once at the end
    let mut c = jt_vec(w, g);
    face_multipliers(w, b_of, &c);
    loop {
        let worst = (0..w.q())
            .filter(|&k| !w.eq[k] && w.u[k] < 0.0)
            .min_by(|&a, &b| w.u[a].total_cmp(&w.u[b]));
        let Some(k) = worst else {
            face_minimizer(w, b_of, g, x);
            return changes;
        };
        w.drop(k, &mut c);
        changes += 1;
        face_multipliers(w, b_of, &c);
    }
}

/// Add the constraints `cons` (inactive, distinct) to the active set at
/// once, by blocks (BLAS-3) instead of one Householder update each: with
/// `D = J' N` for their normals `N`, its trailing rows `D_2 = Q_2 [R_22; 0]`
/// (faer's blocked QR), `R <- [[R_11, D_1], [0, R_22]]` and `J_2 <- J_2
/// Q_2`. A constraint nearly dependent on those before it (`|R_jj| <= 1e-6
/// max |D_j|`, the test of the one-at-a-time warm start) is left out and
/// the rest factored again (removing a dependent column leaves the others'
/// `R_jj` as they were); the main loop adds it if the QP needs it. The
/// multipliers of the new constraints are left at 0: the caller computes
/// the face minimizer. Returns the number added.
fn add_block(w: &mut Work<'_>, cons: &[Con]) -> usize {
    use faer::linalg::householder::{
        apply_block_householder_sequence_on_the_right_in_place_scratch,
        apply_block_householder_sequence_on_the_right_in_place_with_conj,
    };
    use faer::linalg::qr::no_pivoting::factor as qr;
    use faer::Conj;
    let n = w.n;
    let q = w.q();
    let cons = &cons[..cons.len().min(n - q)];
    if cons.is_empty() {
        return 0;
    }
    // D = J' N, streaming J once (column k of J against every normal:
    // one gather per normal entry from a column in cache, where J' n_c
    // one constraint at a time gathers from all of J for each); the
    // normals' entries (sign included) gathered first
    let mut ptr = Vec::with_capacity(cons.len() + 1);
    let (mut cols, mut vals) = (Vec::new(), Vec::new());
    ptr.push(0);
    for &c in cons {
        match c {
            Con::Row(i, s) => {
                for p in w.rows.ptr[i]..w.rows.ptr[i + 1] {
                    cols.push(w.rows.col[p]);
                    vals.push(s * w.rows.val[w.rows.src[p]]);
                }
            }
            Con::Var(jv, s) => {
                cols.push(jv);
                vals.push(s);
            }
        }
        ptr.push(cols.len());
    }
    // D row-major (each column of J writes one contiguous row of D); the
    // constraints still in play are the columns `keep`
    let nc = cons.len();
    let mut dt = vec![0.0; n * nc];
    for (jk, row) in w.j.chunks_exact(n).zip(dt.chunks_exact_mut(nc)) {
        for (ci, o) in row.iter_mut().enumerate() {
            let (a, b) = (ptr[ci], ptr[ci + 1]);
            *o = cols[a..b]
                .iter()
                .zip(&vals[a..b])
                .map(|(&c, &v)| v * jk[c])
                .sum();
        }
    }
    let mut scale = vec![0.0f64; nc];
    for row in dt.chunks_exact(nc) {
        for (s, &v) in scale.iter_mut().zip(row) {
            *s = s.max(v.abs());
        }
    }
    let mut keep: Vec<usize> = (0..nc).collect();
    let p = n - q;
    loop {
        // (k <= p: `cons` was cut to the free dimensions)
        let k = keep.len();
        if k == 0 {
            return 0;
        }
        let mut d2 = Mat::<f64>::zeros(p, k);
        for (c, &ci) in keep.iter().enumerate() {
            for r in 0..p {
                d2[(r, c)] = dt[(q + r) * nc + ci];
            }
        }
        let bs = qr::recommended_block_size::<f64>(p, k);
        let mut hf = Mat::<f64>::zeros(bs, k);
        let req = qr::qr_in_place_scratch::<f64>(p, k, bs, Par::Seq, Default::default())
            .or(apply_block_householder_sequence_on_the_right_in_place_scratch::<f64>(p, bs, n));
        let mut buf = faer::dyn_stack::MemBuffer::new(req);
        let stack = faer::dyn_stack::MemStack::new(&mut buf);
        qr::qr_in_place(
            d2.as_mut(),
            hf.as_mut(),
            Par::Seq,
            stack,
            Default::default(),
        );
        // dependent columns: drop them and factor the rest again
        let before = keep.len();
        let mut c = 0;
        keep.retain(|&ci| {
            let rjj = d2[(c, c)].abs();
            c += 1;
            !(scale[ci] == 0.0 || rjj <= 1e-6 * scale[ci])
        });
        if keep.len() < before {
            continue;
        }
        // J_2 <- J_2 Q_2
        let stack = faer::dyn_stack::MemStack::new(&mut buf);
        apply_block_householder_sequence_on_the_right_in_place_with_conj(
            d2.as_ref(),
            hf.as_ref(),
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut w.j[q * n..], n, p),
            Par::Seq,
            stack,
        );
        // R's new columns: D_1 above, R_22 below
        for (c, &ci) in keep.iter().enumerate() {
            let dst = (q + c) * n;
            for r in 0..q {
                w.r[dst + r] = dt[r * nc + ci];
            }
            for r in 0..=c {
                w.r[dst + q + r] = d2[(r, c)];
            }
        }
        for &ci in &keep {
            let c = cons[ci];
            w.act.push(c);
            w.u.push(0.0);
            w.eq.push(false);
            w.mark(c, true);
        }
        return k;
    }
}

/// The minimizer of the QP on the face `N'x = b` of the active set and its
/// multipliers (`H x + g = N u`): with `H^{-1} = J J'` and `L^{-1} N = Q_1 R`,
/// `x = J_1 R^{-T} b - J_2 J_2' g` and `u = R^{-1} (R^{-T} b + J_1' g)`.
fn face_minimizer(w: &mut Work<'_>, b_of: &dyn Fn(Con) -> f64, g: &[f64], x: &mut [f64]) {
    let n = w.n;
    let q = w.q();
    let c = jt_vec(w, g);
    let y = face_multipliers(w, b_of, &c);
    x.fill(0.0);
    for (k, jk) in w.j.chunks_exact(n).enumerate() {
        let f = if k < q { y[k] } else { -c[k] };
        for (xi, v) in x.iter_mut().zip(jk) {
            *xi += f * v;
        }
    }
}

/// `J' v`.
fn jt_vec(w: &Work<'_>, v: &[f64]) -> Vec<f64> {
    w.j.chunks_exact(w.n)
        .map(|jk| jk.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect()
}

/// The multipliers of [`face_minimizer`] into `w.u`, from `c = J' g`:
/// `R' y = b`, `R u = y + c_1`. Returns `y`.
fn face_multipliers(w: &mut Work<'_>, b_of: &dyn Fn(Con) -> f64, c: &[f64]) -> Vec<f64> {
    let n = w.n;
    let q = w.q();
    // R' y = b (column k of R holds R[..=k, k])
    let mut y = vec![0.0; q];
    for k in 0..q {
        let col = &w.r[k * n..k * n + k];
        let s: f64 = col.iter().zip(&y[..k]).map(|(a, b)| a * b).sum();
        y[k] = (b_of(w.act[k]) - s) / w.r[k * n + k];
    }
    let mut u: Vec<f64> = (0..q).map(|k| y[k] + c[k]).collect();
    r_solve(w, &mut u);
    w.u.copy_from_slice(&u);
    y
}

/// `R x = b` in place on `v[..q]`, by columns of `R` (contiguous).
fn r_solve(w: &Work<'_>, v: &mut [f64]) {
    let n = w.n;
    for k in (0..w.q()).rev() {
        let vk = v[k] / w.r[k * n + k];
        v[k] = vk;
        for (vi, rik) in v[..k].iter_mut().zip(&w.r[k * n..k * n + k]) {
            *vi -= rik * vk;
        }
    }
}

/// Primal direction `z = J_2 d_2` and dual direction `r = R^{-1} d_1`;
/// returns `z' n = |d_2|^2`.
fn step_dirs(w: &Work<'_>, d: &[f64], z: &mut [f64], r: &mut [f64]) -> f64 {
    let n = w.n;
    let q = w.q();
    let zn = d[q..].iter().map(|c| c * c).sum();
    matmul(
        MatMut::from_column_major_slice_mut(z, n, 1),
        Accum::Replace,
        MatRef::from_column_major_slice(&w.j[q * n..], n, n - q),
        MatRef::from_column_major_slice(&d[q..], n - q, 1),
        1.0,
        Par::Seq,
    );
    r[..q].copy_from_slice(&d[..q]);
    r_solve(w, r);
    zn
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::*;

    /// Dense rows to the sparse layout.
    struct Dense {
        ptr: Vec<usize>,
        col: Vec<usize>,
        src: Vec<usize>,
        val: Vec<f64>,
    }
    impl Dense {
        fn rows<'a>(&'a self, lo: &'a [f64], hi: &'a [f64]) -> Rows<'a> {
            Rows {
                ptr: &self.ptr,
                col: &self.col,
                src: &self.src,
                val: &self.val,
                lo,
                hi,
            }
        }
    }

    fn sparse(a: &[Vec<f64>]) -> Dense {
        let (mut ptr, mut col, mut src, mut val) = (vec![0], vec![], vec![], vec![]);
        for row in a {
            for (j, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    col.push(j);
                    src.push(val.len());
                    val.push(v);
                }
            }
            ptr.push(col.len());
        }
        Dense { ptr, col, src, val }
    }

    /// Reference solution by clarabel.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        h: &[f64],
        g: &[f64],
        a: &[Vec<f64>],
        lo: &[f64],
        hi: &[f64],
        dl: &[f64],
        du: &[f64],
    ) -> Option<Vec<f64>> {
        let n = g.len();
        let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
        for r in 0..n {
            for c in r..n {
                if h[r * n + c] != 0.0 {
                    pi.push(r);
                    pj.push(c);
                    pv.push(h[r * n + c]);
                }
            }
        }
        let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
        let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
        let mut nr = 0;
        let mut eq = 0;
        for (i, row) in a.iter().enumerate() {
            if lo[i] == hi[i] {
                for (j, &v) in row.iter().enumerate() {
                    ai.push(nr);
                    aj.push(j);
                    av.push(v);
                }
                b.push(lo[i]);
                nr += 1;
                eq += 1;
            }
        }
        for (i, row) in a.iter().enumerate() {
            if lo[i] == hi[i] {
                continue;
            }
            for (sgn, bound) in [(-1.0, -lo[i]), (1.0, hi[i])] {
                if bound.is_finite() {
                    for (j, &v) in row.iter().enumerate() {
                        ai.push(nr);
                        aj.push(j);
                        av.push(sgn * v);
                    }
                    b.push(bound);
                    nr += 1;
                }
            }
        }
        for j in 0..n {
            for (sgn, bound) in [(-1.0, -dl[j]), (1.0, du[j])] {
                if bound.is_finite() {
                    ai.push(nr);
                    aj.push(j);
                    av.push(sgn);
                    b.push(bound);
                    nr += 1;
                }
            }
        }
        let am = CscMatrix::new_from_triplets(nr, n, ai, aj, av);
        let mut cones = vec![];
        if eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(eq));
        }
        if nr > eq {
            cones.push(SupportedConeT::NonnegativeConeT(nr - eq));
        }
        let st = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-11)
            .tol_gap_rel(1e-11)
            .tol_feas(1e-11)
            .build()
            .unwrap();
        let mut s = DefaultSolver::new(&p, g, &am, &b, &cones, st).unwrap();
        s.solve();
        matches!(s.solution.status, SolverStatus::Solved).then(|| s.solution.x.clone())
    }

    /// Seeded pseudo-random numbers in [-1, 1) (the workspace's `rand`).
    struct Rng(rand::rngs::Xoshiro256PlusPlus);
    impl Rng {
        fn new(seed: u64) -> Self {
            Rng(rand::SeedableRng::seed_from_u64(seed))
        }
        fn next(&mut self) -> f64 {
            rand::RngExt::random_range(&mut self.0, -1.0..1.0)
        }
    }

    fn objective(h: &[f64], g: &[f64], x: &[f64]) -> f64 {
        let n = g.len();
        let mut f = 0.0;
        for r in 0..n {
            f += g[r] * x[r];
            for c in 0..n {
                f += 0.5 * x[r] * h[r * n + c] * x[c];
            }
        }
        f
    }

    #[test]
    fn random_qps_match_clarabel_and_satisfy_kkt() {
        let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
        let mut solved = 0;
        let mut warm_saved = 0u32;
        for case in 0..60 {
            let n = 3 + case % 9;
            let m = 2 + (case * 7) % 25;
            // H = B'B + 0.1 I
            let b: Vec<f64> = (0..n * n).map(|_| rng.next()).collect();
            let mut h = vec![0.0; n * n];
            for r in 0..n {
                for c in 0..n {
                    h[r * n + c] = (0..n).map(|k| b[k * n + r] * b[k * n + c]).sum::<f64>()
                        + if r == c { 0.1 } else { 0.0 };
                }
            }
            let g: Vec<f64> = (0..n).map(|_| 3.0 * rng.next()).collect();
            let a: Vec<Vec<f64>> = (0..m)
                .map(|_| {
                    (0..n)
                        .map(|_| {
                            let v = rng.next();
                            if v.abs() < 0.3 {
                                0.0
                            } else {
                                v
                            }
                        })
                        .collect()
                })
                .collect();
            // feasible by construction around a random point x0
            let x0: Vec<f64> = (0..n).map(|_| rng.next()).collect();
            let (mut lo, mut hi) = (vec![], vec![]);
            for (i, row) in a.iter().enumerate() {
                let v: f64 = row.iter().zip(&x0).map(|(p, q)| p * q).sum();
                match i % 4 {
                    0 => {
                        lo.push(v - 0.2 * rng.next().abs());
                        hi.push(f64::INFINITY);
                    }
                    1 => {
                        lo.push(f64::NEG_INFINITY);
                        hi.push(v + 0.2 * rng.next().abs());
                    }
                    2 if i < 3 => {
                        lo.push(v);
                        hi.push(v);
                    }
                    _ => {
                        lo.push(v - 0.3 * rng.next().abs());
                        hi.push(v + 0.3 * rng.next().abs());
                    }
                }
            }
            let dl: Vec<f64> = x0.iter().map(|v| v - 0.5).collect();
            let du: Vec<f64> = x0
                .iter()
                .enumerate()
                .map(|(j, v)| if j % 3 == 0 { f64::INFINITY } else { v + 0.5 })
                .collect();
            let s = sparse(&a);
            let rows = s.rows(&lo, &hi);
            let sol = solve(&h, &g, &rows, &dl, &du, &[]).expect("feasible QP");
            // warm starts from the right active set and from a wrong guess
            // (random sides of random rows and variables) solve the same QP
            let exact = solve(&h, &g, &rows, &dl, &du, &sol.active).expect("warm");
            let mut guess: Vec<Con> = Vec::new();
            for k in 0..a.len() + n {
                let (take, sign) = (rng.next() > 0.3, rng.next().signum());
                if take && k < a.len() {
                    guess.push(Con::Row(k, sign));
                } else if take {
                    guess.push(Con::Var(k - a.len(), sign));
                }
            }
            let wrong = solve(&h, &g, &rows, &dl, &du, &guess).expect("warm from a guess");
            for other in [&exact, &wrong] {
                let dev = other
                    .d
                    .iter()
                    .zip(&sol.d)
                    .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
                assert!(dev < 1e-7, "warm start moved the solution by {dev}");
            }
            let eqs = lo.iter().zip(&hi).filter(|(l, h)| l == h).count() as u32;
            assert!(
                exact.iterations <= eqs + sol.active.len() as u32,
                "warm start from the solution's active set: {} changes for {} + {}",
                exact.iterations,
                eqs,
                sol.active.len()
            );
            warm_saved += sol.iterations - exact.iterations.min(sol.iterations);
            // KKT: stationarity, feasibility, sign and complementarity
            let mut res: Vec<f64> = (0..n)
                .map(|r| g[r] + (0..n).map(|c| h[r * n + c] * sol.d[c]).sum::<f64>() + sol.z[r])
                .collect();
            for (i, row) in a.iter().enumerate() {
                for j in 0..n {
                    res[j] += row[j] * sol.lambda[i];
                }
                let v: f64 = row.iter().zip(&sol.d).map(|(p, q)| p * q).sum();
                assert!(v >= lo[i] - 1e-9 && v <= hi[i] + 1e-9, "row {i} infeasible");
                if sol.lambda[i] > 1e-10 {
                    assert!((v - hi[i]).abs() < 1e-8, "upper multiplier off the bound");
                }
                if sol.lambda[i] < -1e-10 {
                    assert!((v - lo[i]).abs() < 1e-8, "lower multiplier off the bound");
                }
            }
            assert!(res.iter().all(|r| r.abs() < 1e-8), "stationarity {res:?}");
            if let Some(xr) = reference(&h, &g, &a, &lo, &hi, &dl, &du) {
                let (f1, f2) = (objective(&h, &g, &sol.d), objective(&h, &g, &xr));
                assert!((f1 - f2).abs() <= 1e-6 * (1.0 + f2.abs()), "{f1} vs {f2}");
                solved += 1;
            }
        }
        assert!(solved >= 50, "clarabel solved only {solved} references");
        assert!(warm_saved > 0, "warm starts never saved a change");
    }

    #[test]
    fn infeasible_and_nonconvex_are_reported() {
        let h = vec![1.0, 0.0, 0.0, 1.0];
        let g = vec![0.0, 0.0];
        let s = sparse(&[vec![1.0, 1.0], vec![1.0, 1.0]]);
        let (lo, hi) = (vec![1.0, f64::NEG_INFINITY], vec![f64::INFINITY, 0.0]);
        let rows = s.rows(&lo, &hi);
        let inf = [f64::INFINITY; 2];
        let ninf = [f64::NEG_INFINITY; 2];
        assert_eq!(
            solve(&h, &g, &rows, &ninf, &inf, &[]).unwrap_err(),
            DualQpError::Infeasible
        );
        let hn = vec![1.0, 0.0, 0.0, -1.0];
        assert_eq!(
            solve(&hn, &g, &rows, &ninf, &inf, &[]).unwrap_err(),
            DualQpError::NotConvex
        );
    }

    /// Only the values the rows read must be finite (a block's rows read
    /// a part of the whole Jacobian's value array).
    #[test]
    fn only_the_values_read_are_checked() {
        let h = vec![1.0, 0.0, 0.0, 1.0];
        let g = vec![-1.0, 0.0];
        let (ptr, col, src) = ([0, 1], [0], [1]);
        let (lo, hi) = ([f64::NEG_INFINITY], [0.5]);
        let inf = [f64::INFINITY; 2];
        let ninf = [f64::NEG_INFINITY; 2];
        let unread_nan = [f64::NAN, 1.0];
        let rows = |val| Rows {
            ptr: &ptr,
            col: &col,
            src: &src,
            val,
            lo: &lo,
            hi: &hi,
        };
        // d_0 <= 0.5 binds: d = (0.5, 0)
        let sol = solve(&h, &g, &rows(&unread_nan), &ninf, &inf, &[]).unwrap();
        assert!(
            (sol.d[0] - 0.5).abs() < 1e-12 && sol.d[1] == 0.0,
            "{:?}",
            sol.d
        );
        let read_nan = [1.0, f64::NAN];
        assert_eq!(
            solve(&h, &g, &rows(&read_nan), &ninf, &inf, &[]).unwrap_err(),
            DualQpError::NonFinite
        );
    }

    #[test]
    fn dependent_consistent_equalities_are_accepted() {
        let h = vec![2.0, 0.0, 0.0, 2.0];
        let g = vec![-2.0, -5.0];
        let s = sparse(&[vec![1.0, 1.0], vec![2.0, 2.0]]);
        let (lo, hi) = (vec![1.0, 2.0], vec![1.0, 2.0]);
        let rows = s.rows(&lo, &hi);
        let inf = [f64::INFINITY; 2];
        let ninf = [f64::NEG_INFINITY; 2];
        let sol = solve(&h, &g, &rows, &ninf, &inf, &[]).unwrap();
        // min (x-1)^2 + (y-2.5)^2 on x + y = 1: x = -0.25, y = 1.25
        assert!((sol.d[0] + 0.25).abs() < 1e-12 && (sol.d[1] - 1.25).abs() < 1e-12);
    }
}
