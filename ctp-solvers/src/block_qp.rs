//! The SQP's QP for fleets: the dual active-set method of [`crate::dual_qp`]
//! per block of variables, the blocks tied by a dual Newton method on the
//! few equality rows that couple them.
//!
//! The QP is the one of [`crate::dual_qp::solve`]. On a fleet its Hessian is
//! block diagonal (one block per aircraft, or per group of aircraft whose
//! separation rows carry a multiplier), and nearly every row reads one
//! block: the only rows across blocks are the timing rows (`T_j = T_1`, a
//! sequence) and the separation rows of pairs within reach. The dense
//! method costs `O(n^3)` per QP for its factorization and `O(n^2)` per
//! active-set change, `n` the whole fleet's variables; here each block
//! costs what its own size says.
//!
//! * **Blocks**: the connected components of the Hessian's nonzeros, merged
//!   along every inequality row across blocks that the warm start names
//!   (it was active in the last QP). If there is one block, or one holds
//!   more than half the variables, or the QP is small, the dense method
//!   solves the QP as it is.
//! * **Coupling equalities** (rows across blocks with `lo == hi`): their
//!   multipliers `y` are the unknowns of the concave dual function
//!   `phi(y) = sum_b min_{d_b feasible for block b} (1/2 d_b'H_b d_b +
//!   (g_b + A_b'y)'d_b) - y'c`, whose gradient is the residual of the
//!   coupling rows, `r = A d(y) - c`. Each block's minimum is its own QP
//!   (the dual active-set method, warm-started from its last active set),
//!   and while the active sets stay, `d_b` moves by `-M_b A_b' dy` with
//!   `M_b = J_2 J_2'` from that method's factorization
//!   ([`crate::dual_qp::solve_probed`]). So `S = sum_b A_b M_b A_b'` is
//!   the dual Hessian (negated), and `dy = S^{-1} r` is Newton's step:
//!   exact when the active sets do not change. Otherwise a
//!   Levenberg-Marquardt term keeps the steps that raise `phi` (or cut the
//!   residual tenfold); see `Partition::dual_newton`. This is the dual
//!   Newton strategy of Frasch, Sager and Diehl (qpDUNES, 2015), here over
//!   the blocks of a fleet rather than the stages of a horizon.
//! * **Coupling inequalities** (separation rows across blocks) are left
//!   out and checked at the solution: one that the step violates merges
//!   the blocks it reads, and the QP is solved again from the active sets
//!   found. When none is violated, every block's KKT conditions, the
//!   coupling equalities and the left-out rows (inactive, multiplier 0)
//!   make the KKT conditions of the whole QP: the solution is the dense
//!   method's, up to roundoff.
//! * When the dual Newton method does not converge within its budget
//!   (`Partition::newton_budget`: about half the dense solve's cost in
//!   block solves) or `S` is singular with a residual left, the dense
//!   method solves the whole QP, so the answer never depends on the
//!   decomposition succeeding. Far from the solution the blocks' active
//!   sets change with nearly every step and the dual function has kinks
//!   close together, so the steps there are short; in the SQP's tail the
//!   coupling multipliers start at the last QP's (`lambda0`) and one or
//!   two steps end it. On a generated 16-aircraft fleet (N_c = 100,
//!   default pipeline) every QP was solved by blocks (39 of 95 in one
//!   step, 70 in at most three, one in 99), against 75 of 99 with a budget
//!   of 6 steps; the pipeline took 6.9 s against 19.9 s (budget 6) and
//!   34.6 s (the dense method).

// Index-coupled loops over rows, blocks and multipliers read clearer with
// indices.
#![allow(clippy::needless_range_loop)]

use crate::dense::{connected_blocks, Cholesky};
use crate::dual_qp::{self, Con, DualQpError, DualQpSol, Probe, Rows};

/// Variables from which [`solve`] looks for blocks (below, the dense
/// factorization is cheap and the decomposition not worth its setup).
pub const MIN_VARS: usize = 200;

/// Bounds of the dual Newton steps per partition before the dense method
/// takes over ([`Partition::newton_budget`]).
const NEWTON_MIN: usize = 10;
const NEWTON_MAX: usize = 200;

/// A block's QP solution at some coupling multipliers: the solution, its
/// value, and `J' a` of each coupling row's piece `a` on the block, whose
/// entries from `q` on are `J_2' a` ([`crate::dual_qp::solve_probed`]).
struct BlockSol {
    sol: DualQpSol,
    value: f64,
    images: Vec<Vec<f64>>,
    q: usize,
}

/// Every block's QP at some coupling multipliers `y`: the solutions, the
/// dual function, the coupling residuals `r` and their scales (`1 + |c|`
/// plus the sum of `|a_p d_p|` over the row's entries).
struct Eval {
    sols: Vec<BlockSol>,
    phi: f64,
    r: Vec<f64>,
    scale: Vec<f64>,
}

impl Eval {
    /// Whether the residuals meet the coupling rows to roundoff.
    fn converged(&self) -> bool {
        self.r
            .iter()
            .zip(&self.scale)
            .all(|(ri, s)| ri.abs() <= 1e-11 * s)
    }

    fn rmax(&self) -> f64 {
        self.r.iter().fold(0.0f64, |a, v| a.max(v.abs()))
    }
}

/// One block: its variables, its rows (those reading only its variables),
/// the pieces of the coupling equalities on it, and its last solution.
struct Block {
    vars: Vec<usize>,
    h: Vec<f64>,
    g: Vec<f64>,
    /// Global indices of its rows; `ptr`/`col` (local columns)/`src` as in
    /// [`Rows`], the values from the whole QP's `val`.
    rows: Vec<usize>,
    ptr: Vec<usize>,
    col: Vec<usize>,
    src: Vec<usize>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    dl: Vec<f64>,
    du: Vec<f64>,
    /// The coupling equalities reading this block: index into the list of
    /// coupling rows, and the row's entries on this block (local columns).
    coupling: Vec<usize>,
    probes: Vec<Probe>,
    /// Warm start of its next QP (the last accepted active set).
    warm: Vec<Con>,
}

impl Block {
    /// Solve the block's QP with `y` on the coupling rows: its solution,
    /// value and probe images (the block's warm start is its last
    /// accepted active set).
    fn solve(&self, val: &[f64], y: &[f64]) -> Result<BlockSol, DualQpError> {
        let mut g = self.g.clone();
        for (&ci, p) in self.coupling.iter().zip(&self.probes) {
            for (&c, &v) in p.cols.iter().zip(&p.vals) {
                g[c] += y[ci] * v;
            }
        }
        let rows = Rows {
            ptr: &self.ptr,
            col: &self.col,
            src: &self.src,
            val,
            lo: &self.lo,
            hi: &self.hi,
        };
        let (sol, images, q) = dual_qp::solve_probed(
            &self.h,
            &g,
            &rows,
            &self.dl,
            &self.du,
            &self.warm,
            &self.probes,
        )?;
        let k = self.vars.len();
        let d = &sol.d;
        let mut value = 0.0;
        for i in 0..k {
            let hd: f64 = self.h[i * k..i * k + k]
                .iter()
                .zip(d)
                .map(|(a, b)| a * b)
                .sum();
            value += d[i] * (0.5 * hd + g[i]);
        }
        Ok(BlockSol {
            sol,
            value,
            images,
            q,
        })
    }
}

/// Solve the QP of [`crate::dual_qp::solve`] (same arguments, same
/// solution) block by block where its structure allows; see the module
/// documentation. `lambda0` (possibly empty) guesses the rows'
/// multipliers: the coupling equalities' start there. Also says whether
/// the blocks solved it (`false`: the dense method).
pub fn solve(
    h: &[f64],
    g: &[f64],
    rows: &Rows<'_>,
    dl: &[f64],
    du: &[f64],
    warm: &[Con],
    lambda0: &[f64],
) -> (Result<DualQpSol, DualQpError>, bool) {
    let n = g.len();
    let m = rows.lo.len();
    let dense = || (dual_qp::solve(h, g, rows, dl, du, warm), false);
    // (non-finite data: the dense method reports it)
    let finite = dual_qp::finite_data(h, g, rows, dl, du);
    if n < MIN_VARS || h.len() != n * n || !finite {
        return dense();
    }
    // the Hessian's pattern, then the warm start's rows across blocks
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if h[i * n + j] != 0.0 || h[j * n + i] != 0.0 {
                edges.push((i, j));
            }
        }
    }
    let row_edges = |i: usize, e: &mut Vec<(usize, usize)>| {
        let cols = &rows.col[rows.ptr[i]..rows.ptr[i + 1]];
        for w in cols.windows(2) {
            e.push((w[0], w[1]));
        }
    };
    for c in warm {
        if let Con::Row(i, _) = *c {
            if i < m {
                row_edges(i, &mut edges);
            }
        }
    }
    let mut warm_now: Vec<Con> = warm.to_vec();
    loop {
        let blocks = connected_blocks(n, edges.iter().copied());
        let largest = blocks.iter().map(Vec::len).max().unwrap_or(0);
        if blocks.len() < 2 || 2 * largest > n {
            return dense();
        }
        let Some(mut part) = Partition::new(&blocks, h, g, rows, dl, du, &warm_now) else {
            return dense();
        };
        // (a block at its iteration limit: the dense method decides)
        let y0 = part
            .coupling
            .iter()
            .map(|&(i, _)| {
                lambda0
                    .get(i)
                    .copied()
                    .filter(|v| v.is_finite())
                    .unwrap_or(0.0)
            })
            .collect();
        let sol = match part.dual_newton(rows, y0) {
            Ok(Some(sol)) => sol,
            Ok(None) | Err(DualQpError::IterationLimit) => return dense(),
            Err(e) => return (Err(e), true),
        };
        // the left-out inequalities across blocks, at the solution
        let mut merged = false;
        for &i in &part.deferred {
            let v = rows.dot(i, &sol.d);
            let (lo, hi) = (rows.lo[i], rows.hi[i]);
            if v < lo - 1e-11 * (1.0 + lo.abs()) || v > hi + 1e-11 * (1.0 + hi.abs()) {
                row_edges(i, &mut edges);
                merged = true;
            }
        }
        if !merged {
            return (Ok(sol), true);
        }
        warm_now = sol.active;
    }
}

/// The blocks of one partition, the coupling equalities and the left-out
/// coupling inequalities.
struct Partition {
    n: usize,
    m: usize,
    blocks: Vec<Block>,
    /// Coupling equalities: global row index and right-hand side.
    coupling: Vec<(usize, f64)>,
    /// Coupling inequalities (checked at the solution).
    deferred: Vec<usize>,
}

impl Block {
    /// The block of the variables `vs`: its part of `H`, `g` and the step
    /// bounds; rows, coupling and warm start empty.
    fn new(vs: &[usize], h: &[f64], g: &[f64], dl: &[f64], du: &[f64]) -> Block {
        let n = g.len();
        let k = vs.len();
        let mut hb = vec![0.0; k * k];
        for (a, &va) in vs.iter().enumerate() {
            for (b, &vb) in vs.iter().enumerate() {
                hb[a * k + b] = h[va * n + vb];
            }
        }
        Block {
            vars: vs.to_vec(),
            h: hb,
            g: vs.iter().map(|&v| g[v]).collect(),
            rows: Vec::new(),
            ptr: vec![0],
            col: Vec::new(),
            src: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            dl: vs.iter().map(|&v| dl[v]).collect(),
            du: vs.iter().map(|&v| du[v]).collect(),
            coupling: Vec::new(),
            probes: Vec::new(),
            warm: Vec::new(),
        }
    }
}

impl Partition {
    /// `None` when the coupling equalities are too many for the dual
    /// Newton system to pay (more than a quarter of the variables).
    fn new(
        vars: &[Vec<usize>],
        h: &[f64],
        g: &[f64],
        rows: &Rows<'_>,
        dl: &[f64],
        du: &[f64],
        warm: &[Con],
    ) -> Option<Partition> {
        let n = g.len();
        let m = rows.lo.len();
        let mut block_of = vec![0usize; n];
        let mut local = vec![0usize; n];
        for (b, vs) in vars.iter().enumerate() {
            for (k, &v) in vs.iter().enumerate() {
                block_of[v] = b;
                local[v] = k;
            }
        }
        let mut blocks: Vec<Block> = vars.iter().map(|vs| Block::new(vs, h, g, dl, du)).collect();
        // rows: inside one block (a row with no entries goes to block 0),
        // or across blocks
        let mut row_block = vec![usize::MAX; m];
        let mut row_local = vec![usize::MAX; m];
        let mut coupling = Vec::new();
        let mut deferred = Vec::new();
        for i in 0..m {
            let (p0, p1) = (rows.ptr[i], rows.ptr[i + 1]);
            let cols = &rows.col[p0..p1];
            let b0 = cols.first().map_or(0, |&c| block_of[c]);
            if cols.iter().all(|&c| block_of[c] == b0) {
                let b = &mut blocks[b0];
                row_block[i] = b0;
                row_local[i] = b.rows.len();
                b.rows.push(i);
                for p in p0..p1 {
                    b.col.push(local[rows.col[p]]);
                    b.src.push(rows.src[p]);
                }
                b.ptr.push(b.col.len());
                b.lo.push(rows.lo[i]);
                b.hi.push(rows.hi[i]);
            } else if rows.lo[i] == rows.hi[i] && rows.lo[i].is_finite() {
                let ci = coupling.len();
                coupling.push((i, rows.lo[i]));
                // the row's entries per block, in column order
                for p in p0..p1 {
                    let b = block_of[rows.col[p]];
                    let blk = &mut blocks[b];
                    if blk.coupling.last() != Some(&ci) {
                        blk.coupling.push(ci);
                        blk.probes.push(Probe::default());
                    }
                    let pr = blk.probes.last_mut().expect("pushed above");
                    pr.cols.push(local[rows.col[p]]);
                    pr.vals.push(rows.val[rows.src[p]]);
                }
            } else if rows.lo[i].is_finite() || rows.hi[i].is_finite() {
                deferred.push(i);
            }
        }
        if 4 * coupling.len() > n {
            return None;
        }
        // each block's part of the warm start, in its order
        for &c in warm {
            match c {
                Con::Row(i, s) if i < m && row_block[i] != usize::MAX => {
                    blocks[row_block[i]].warm.push(Con::Row(row_local[i], s));
                }
                Con::Var(j, s) if j < n => {
                    blocks[block_of[j]].warm.push(Con::Var(local[j], s));
                }
                _ => {}
            }
        }
        Some(Partition {
            n,
            m,
            blocks,
            coupling,
            deferred,
        })
    }

    /// Every block's QP at `y` (or the first error).
    fn evaluate(&self, val: &[f64], y: &[f64]) -> Result<Eval, DualQpError> {
        let sols = self
            .blocks
            .iter()
            .map(|b| b.solve(val, y))
            .collect::<Result<Vec<_>, _>>()?;
        let mut phi = 0.0;
        let mut r: Vec<f64> = self.coupling.iter().map(|&(_, c)| -c).collect();
        let mut scale: Vec<f64> = self.coupling.iter().map(|&(_, c)| 1.0 + c.abs()).collect();
        for (b, bs) in self.blocks.iter().zip(&sols) {
            phi += bs.value;
            for (&ci, p) in b.coupling.iter().zip(&b.probes) {
                let (mut dot, mut abs) = (0.0, 0.0);
                for (&c, v) in p.cols.iter().zip(&p.vals) {
                    let t = v * bs.sol.d[c];
                    dot += t;
                    abs += t.abs();
                }
                r[ci] += dot;
                scale[ci] += abs;
            }
        }
        phi -= y
            .iter()
            .zip(&self.coupling)
            .map(|(yi, &(_, c))| yi * c)
            .sum::<f64>();
        Ok(Eval {
            sols,
            phi,
            r,
            scale,
        })
    }

    /// Dual Newton steps before the dense method takes over: half of `n^3
    /// / sum_b k_b^3`, the dense factorization's cost in block
    /// factorizations (`N^2` for `N` equal blocks), within [`NEWTON_MIN`]
    /// and [`NEWTON_MAX`]. A step costs one QP per block, warm-started, so
    /// a budget that runs out costs about half a dense solve more.
    fn newton_budget(&self) -> usize {
        let cube = |k: usize| (k as f64).powi(3);
        let blocks: f64 = self.blocks.iter().map(|b| cube(b.vars.len())).sum();
        let ratio = cube(self.n) / blocks.max(1.0);
        ((0.5 * ratio) as usize).clamp(NEWTON_MIN, NEWTON_MAX)
    }

    /// The dual Newton method on the coupling equalities' multipliers,
    /// from `y0`. `Ok(None)`: it did not converge (the caller solves the
    /// whole QP densely); `Err`: a block's QP failed (infeasible, not
    /// convex), which the whole QP shares.
    ///
    /// The step is `(S + mu D)^{-1} r` with `D` the diagonal of `sum_b A_b
    /// H_b^{-1} A_b'`, the largest curvature `phi` can have (an active
    /// constraint only lowers it): where a block's active set pins a
    /// coupling row's variables, `S` is singular and the pure Newton step
    /// runs off to where that active set breaks. `mu` (Levenberg-Marquardt)
    /// shrinks tenfold after a step that raised `phi` (or cut the residual
    /// tenfold) and grows tenfold after one that did not; at `mu = 0` and a
    /// steady active set the step is exact.
    fn dual_newton(
        &mut self,
        rows: &Rows<'_>,
        y0: Vec<f64>,
    ) -> Result<Option<DualQpSol>, DualQpError> {
        let mut y = y0;
        let mut cur = self.evaluate(rows.val, &y)?;
        let mut changes = cur.sols.iter().map(|s| s.sol.iterations).sum::<u32>();
        let mut mu = 0.0f64;
        for _ in 0..self.newton_budget() {
            for (b, s) in self.blocks.iter_mut().zip(&cur.sols) {
                b.warm = s.sol.active.clone();
            }
            if cur.converged() {
                return Ok(Some(self.assemble(&cur.sols, &y, changes)));
            }
            let Some(dy) = self.newton_step(&cur.sols, &cur.r, mu) else {
                return Ok(None);
            };
            let yt: Vec<f64> = y.iter().zip(&dy).map(|(a, b)| a + b).collect();
            let trial = self.evaluate(rows.val, &yt)?;
            changes += trial.sols.iter().map(|s| s.sol.iterations).sum::<u32>();
            let rise = trial.phi - cur.phi;
            if rise > 1e-14 * cur.phi.abs() || trial.rmax() <= 0.1 * cur.rmax() {
                y = yt;
                cur = trial;
                mu = if mu <= 1e-10 { 0.0 } else { mu * 0.1 };
            } else {
                mu = (mu * 10.0).max(1e-8);
                if mu > 1e8 {
                    return Ok(None);
                }
            }
        }
        Ok(None)
    }

    /// `dy = (S + mu D)^{-1} r` with `S = sum_b A_b M_b A_b'` and `D` the
    /// diagonal of `sum_b A_b H_b^{-1} A_b'`, both from the probe images (a
    /// tiny ridge where the matrix is singular); `None` when it vanishes or
    /// cannot be factored.
    fn newton_step(&self, sols: &[BlockSol], r: &[f64], mu: f64) -> Option<Vec<f64>> {
        let nc = r.len();
        let mut s = vec![0.0; nc * nc];
        let mut dmax = vec![0.0; nc];
        for (b, bs) in self.blocks.iter().zip(sols) {
            let img = &bs.images;
            for (a, &ia) in b.coupling.iter().enumerate() {
                dmax[ia] += img[a].iter().map(|p| p * p).sum::<f64>();
                for (c, &ic) in b.coupling.iter().enumerate() {
                    let v: f64 = img[a][bs.q..]
                        .iter()
                        .zip(&img[c][bs.q..])
                        .map(|(p, q)| p * q)
                        .sum();
                    s[ia * nc + ic] += v;
                }
            }
        }
        let top = dmax.iter().fold(0.0f64, |a, &v| a.max(v));
        if !(top > 0.0 && top.is_finite()) {
            return None;
        }
        for i in 0..nc {
            s[i * nc + i] += mu * dmax[i];
        }
        let mut chol = Cholesky::new(nc);
        let mut ridge = 1e-12 * top;
        while !chol.factor(&s, ridge, 1e-15 * top) {
            ridge *= 100.0;
            if ridge > 1e-2 * top {
                return None;
            }
        }
        // L L' dy = r
        let l = &chol.l;
        let mut v = r.to_vec();
        for i in 0..nc {
            let mut t = v[i];
            for k in 0..i {
                t -= l[(i, k)] * v[k];
            }
            v[i] = t / l[(i, i)];
        }
        for i in (0..nc).rev() {
            let mut t = v[i];
            for k in i + 1..nc {
                t -= l[(k, i)] * v[k];
            }
            v[i] = t / l[(i, i)];
        }
        v.iter().all(|x| x.is_finite()).then_some(v)
    }

    /// The whole QP's solution from the blocks' (`y` the coupling rows'
    /// multipliers; the left-out rows have none).
    fn assemble(&self, sols: &[BlockSol], y: &[f64], iterations: u32) -> DualQpSol {
        let mut d = vec![0.0; self.n];
        let mut z = vec![0.0; self.n];
        let mut lambda = vec![0.0; self.m];
        let mut active = Vec::new();
        for (b, bs) in self.blocks.iter().zip(sols) {
            let sol = &bs.sol;
            for (k, &v) in b.vars.iter().enumerate() {
                d[v] = sol.d[k];
                z[v] = sol.z[k];
            }
            for (k, &i) in b.rows.iter().enumerate() {
                lambda[i] = sol.lambda[k];
            }
            active.extend(sol.active.iter().map(|&c| match c {
                Con::Row(k, s) => Con::Row(b.rows[k], s),
                Con::Var(k, s) => Con::Var(b.vars[k], s),
            }));
        }
        for (&(i, _), &yi) in self.coupling.iter().zip(y) {
            lambda[i] = yi;
        }
        DualQpSol {
            d,
            lambda,
            z,
            iterations,
            active,
        }
    }
}

#[cfg(test)]
mod tests;
