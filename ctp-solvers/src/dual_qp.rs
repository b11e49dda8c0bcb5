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
    let (jm, mut x) = unconstrained(h, g)?;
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
    let mut dirs = Dirs {
        d: vec![0.0; n],
        z: vec![0.0; n],
        r: vec![0.0; n],
    };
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

    let mut iterations = add_equalities(&mut w, &b_of, dl, du, &mut x, &mut dirs)?;
    if !warm.is_empty() {
        iterations += warm_start(&mut w, warm, &b_of, &norms, g, &mut x);
    }
    loop {
        if iterations > limit {
            return Err(DualQpError::IterationLimit);
        }
        let next = next_violated(&w, &b_of, &norms, dl, du, &x, &mut cand, &mut scan);
        let Some((p, s_p)) = next else { break };
        add_violated(
            &mut w,
            &b_of,
            p,
            s_p,
            &mut x,
            &mut dirs,
            &mut iterations,
            limit,
        )?;
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(DualQpError::NonFinite);
    }
    Ok(solution(&w, x, iterations, probes))
}

/// Scratch directions of one step: `J' n` of the constraint's normal, the
/// primal step direction and the multipliers' (see [`step_dirs`]).
struct Dirs {
    d: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
}

/// The factor of `H = L L'`, `J = L^{-T}` (column `k` of `J` is row `k` of
/// `L^{-1}`; row-major in the result) and the unconstrained minimizer `x =
/// -H^{-1} g = -J J' g`.
fn unconstrained(h: &[f64], g: &[f64]) -> Result<(Vec<f64>, Vec<f64>), DualQpError> {
    let n = g.len();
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
    let mut x = vec![0.0; n];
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
    Ok((jm, x))
}

/// The equalities first (rows with `lo == hi`, fixed variables), each
/// with the sign that makes it violated or active, by full steps; one
/// dependent on those already active is skipped when consistent. Returns
/// the iterations.
fn add_equalities(
    w: &mut Work<'_>,
    b_of: &dyn Fn(Con) -> f64,
    dl: &[f64],
    du: &[f64],
    x: &mut [f64],
    dirs: &mut Dirs,
) -> Result<u32, DualQpError> {
    let (n, rows) = (w.n, w.rows);
    let m = rows.len();
    let Dirs { d, z, r: rdir } = dirs;
    let mut iterations = 0;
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
        let mut s = w.normal_dot(c, x) - b_of(c);
        if s > 0.0 {
            c = match c {
                Con::Row(i, _) => Con::Row(i, -1.0),
                Con::Var(j, _) => Con::Var(j, -1.0),
            };
            s = -s;
        }
        w.jt_normal(c, d);
        let q = w.q();
        let zn = step_dirs(w, d, z, rdir);
        let tol = 1e-12 * (1.0 + b_of(c).abs());
        if zn <= 1e-14 * d.iter().map(|v| v * v).sum::<f64>().max(1e-300) {
            // dependent on the equalities already active
            if s.abs() <= 1e-9 * (1.0 + b_of(c).abs()) {
                continue;
            }
            return Err(DualQpError::Infeasible);
        }
        let t = if s < -tol { -s / zn } else { 0.0 };
        for (xi, zi) in x.iter_mut().zip(z.iter()) {
            *xi += t * zi;
        }
        for k in 0..q {
            w.u[k] -= t * rdir[k];
        }
        if !w.add(c, t, true, d, z) {
            return Err(DualQpError::Infeasible);
        }
        iterations += 1;
    }
    Ok(iterations)
}

/// The next violated inactive inequality and its value `sign a'x - b`:
/// from the list of the last full scan (most violated first, each
/// re-checked at the current point), or a new scan when the list is used
/// up. Any violated constraint is a valid choice of the method; the list
/// saves a scan over all rows per active-set change.
#[allow(clippy::too_many_arguments)]
fn next_violated(
    w: &Work<'_>,
    b_of: &dyn Fn(Con) -> f64,
    norms: &[f64],
    dl: &[f64],
    du: &[f64],
    x: &[f64],
    cand: &mut Vec<Con>,
    scan: &mut Vec<(f64, Con)>,
) -> Option<(Con, f64)> {
    let (n, rows) = (w.n, w.rows);
    while let Some(c) = cand.pop() {
        let active = w.is_active(c);
        let s = w.normal_dot(c, x) - b_of(c);
        if !active && s < -1e-11 * (1.0 + b_of(c).abs()) {
            return Some((c, s));
        }
    }
    scan.clear();
    for i in 0..rows.len() {
        if w.in_row[i] || norms[i] == 0.0 {
            continue;
        }
        let v = rows.dot(i, x);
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
    cand.pop().map(|c| (c, w.normal_dot(c, x) - b_of(c)))
}

/// The steps that make the violated `p` (value `s_p`) active: partial
/// steps drop the first inequality whose multiplier reaches zero, the
/// full step adds `p` (Goldfarb and Idnani's step loop).
#[allow(clippy::too_many_arguments)]
fn add_violated(
    w: &mut Work<'_>,
    b_of: &dyn Fn(Con) -> f64,
    p: Con,
    mut s_p: f64,
    x: &mut [f64],
    dirs: &mut Dirs,
    iterations: &mut u32,
    limit: u32,
) -> Result<(), DualQpError> {
    let Dirs { d, z, r: rdir } = dirs;
    let mut u_p = 0.0;
    loop {
        *iterations += 1;
        if *iterations > limit {
            return Err(DualQpError::IterationLimit);
        }
        w.jt_normal(p, d);
        let q = w.q();
        let zn = step_dirs(w, d, z, rdir);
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
            for (xi, zi) in x.iter_mut().zip(z.iter()) {
                *xi += t * zi;
            }
        }
        if t2 <= t1 {
            if !w.add(p, u_p, false, d, z) {
                return Err(DualQpError::Infeasible);
            }
            return Ok(());
        }
        // drop the blocking constraint and continue with p
        w.drop(kdrop, &mut []);
        // (stays negative but for roundoff: the partial step is shorter
        // than the full one)
        s_p = (w.normal_dot(p, x) - b_of(p)).min(0.0);
    }
}

/// The solution at `x`: multipliers of the active set (sign convention of
/// [`DualQpSol`]), the active inequalities, the probes' images and the
/// number of active constraints.
fn solution(
    w: &Work<'_>,
    x: Vec<f64>,
    iterations: u32,
    probes: &[Probe],
) -> (DualQpSol, Vec<Vec<f64>>, usize) {
    let (n, m) = (w.n, w.rows.len());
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
    (
        DualQpSol {
            d: x,
            lambda,
            z: zb,
            iterations,
            active,
        },
        images,
        q,
    )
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

mod warm;
use warm::warm_start;

#[cfg(test)]
mod tests;
