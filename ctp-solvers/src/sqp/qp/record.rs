//! Recording and replaying the SQP's QPs, to measure its QP solvers on the
//! QPs it meets (docs/solvers.md, "The QP solvers").
//!
//! With the environment variable `CTP_QP_DUMP=DIR` every QP the SQP solves
//! is written to `DIR/qp-<process>-<solve>-<qp>.cbor` (CBOR) ([`RecordedQp`]):
//! the model, the linearization, the bounds, the step box, the screened
//! rows, the active set it starts from, and the route the SQP took (the
//! QP counters of the solvers it called) with its time.
//! `CTP_QP_DUMP_EVERY=k` keeps every `k`-th QP of a solve and every QP
//! that did not end in the first solver tried (cold, elastic, failed).
//! [`replay`] solves a recorded QP again by one [`Candidate`] (the
//! `qp_replay` example times them).

use super::{active_set, elastic, ipm, QpData, QpSol};
use crate::dual_qp::Con;
use crate::sqp::hessian::Model;
use crate::sqp::rows::{row_viol, within_reach, Csr};
use crate::sqp::SqpRun;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Solves recorded by this process (the file names' second field).
static SOLVES: AtomicUsize = AtomicUsize::new(0);

/// Where and how often QPs are recorded (from the environment).
#[derive(Debug)]
pub(in crate::sqp) struct Recorder {
    dir: Option<PathBuf>,
    every: usize,
    solve: usize,
    count: usize,
}

impl Default for Recorder {
    fn default() -> Self {
        let dir = std::env::var_os("CTP_QP_DUMP").map(PathBuf::from);
        let every = std::env::var("CTP_QP_DUMP_EVERY")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1usize)
            .max(1);
        let solve = match dir {
            Some(_) => SOLVES.fetch_add(1, Ordering::Relaxed),
            None => 0,
        };
        Recorder {
            dir,
            every,
            solve,
            count: 0,
        }
    }
}

impl Recorder {
    pub(in crate::sqp) fn on(&self) -> bool {
        self.dir.is_some()
    }
}

/// One recorded QP (see the module docs): the data of [`QpData`] with the
/// Jacobian in coordinates, the dense model's nonzeros, and the route.
#[derive(Serialize, Deserialize, Clone, Debug)]
pub struct RecordedQp {
    pub n: usize,
    pub m: usize,
    /// The model was sparse (the sparse path).
    pub sparse: bool,
    /// The model's nonzeros `(row, col, value)`: every one of a dense
    /// model, the upper triangle of a sparse one.
    pub h: Vec<(u32, u32, f64)>,
    pub grad: Vec<f64>,
    pub c: Vec<f64>,
    pub jac_rows: Vec<usize>,
    pub jac_cols: Vec<usize>,
    pub jac: Vec<f64>,
    pub gl: Vec<f64>,
    pub gu: Vec<f64>,
    pub x: Vec<f64>,
    pub xl: Vec<f64>,
    pub xu: Vec<f64>,
    /// The step box (infinite: none).
    pub radius: f64,
    pub elastic_radius: f64,
    /// The screened rows the QP started with.
    pub rows: Vec<usize>,
    /// The active set the dual active-set method starts from: `(row?,
    /// index, sign)`.
    pub warm: Vec<(bool, usize, f64)>,
    /// The multipliers of the iterate (the block method's guess).
    pub lambda0: Vec<f64>,
    pub nu: f64,
    pub try_plain: bool,
    /// The QP counters of this QP (what the SQP called).
    pub route: BTreeMap<String, u64>,
    /// Seconds the SQP spent on it.
    pub seconds: f64,
    /// Whether the SQP got a step, and from the elastic QP.
    pub solved: bool,
    pub elastic: bool,
}

/// A QP solver (or route) to replay a recorded QP with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Candidate {
    /// The dense dual active-set method over every row, from the recorded
    /// active set (`warm`) or from the unconstrained minimum.
    ActiveSet { warm: bool },
    /// The same QP block by block ([`crate::block_qp`]).
    Blocks { warm: bool },
    /// The sparse interior-point method with row generation from the
    /// screened rows.
    Ipm,
    /// Clarabel's elastic QP as a plain QP solver: the plain QP's step box,
    /// the screened rows and row generation, weight `nu`.
    Clarabel { nu: f64 },
    /// The SQP's elastic QP: within the elastic step bound, over the rows
    /// within its reach, with the recorded weight.
    Elastic,
}

/// A replayed QP's step: `d`, the model's value `1/2 d'Hd + g'd`, the
/// linearized l1 violation over every row, the method's iterations, the
/// largest row multiplier.
#[derive(Clone, Debug)]
pub struct Replayed {
    pub d: Vec<f64>,
    pub value: f64,
    pub lin_viol: f64,
    pub iterations: u32,
    pub lambda_max: f64,
    pub elastic: bool,
}

impl RecordedQp {
    pub fn load(path: &std::path::Path) -> Result<Self, String> {
        let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        ciborium::from_reader(std::io::BufReader::new(file))
            .map_err(|e| format!("{}: {e}", path.display()))
    }
    /// No active set to start from (the first QP of a cold start).
    pub fn cold(&self) -> bool {
        self.warm.is_empty()
    }
    fn model(&self) -> Model {
        let n = self.n;
        if self.sparse {
            let mut sp = crate::sparse::SpSym::pattern(
                n,
                self.h.iter().map(|&(r, c, _)| (r as usize, c as usize)),
            );
            for &(r, c, v) in &self.h {
                let (r, c) = (r.min(c) as usize, r.max(c) as usize);
                let p = (sp.col_ptr[c]..sp.col_ptr[c + 1])
                    .find(|&p| sp.row_idx[p] == r)
                    .expect("pattern holds every entry");
                sp.val[p] = v;
            }
            Model::Sparse(sp)
        } else {
            let mut h = vec![0.0; n * n];
            for &(r, c, v) in &self.h {
                h[r as usize * n + c as usize] = v;
            }
            Model::Dense(h)
        }
    }
    fn warm_set(&self) -> Vec<Con> {
        let con = |&(row, i, s): &(bool, usize, f64)| match row {
            true => Con::Row(i, s),
            false => Con::Var(i, s),
        };
        self.warm.iter().map(con).collect()
    }
}

/// Solve the recorded QP `q` again by `cand`.
pub fn replay(q: &RecordedQp, cand: Candidate) -> Result<Replayed, String> {
    let h = q.model();
    let csr = Csr::new(q.m, &q.jac_rows, &q.jac_cols);
    let data = QpData {
        n: q.n,
        h: &h,
        grad: &q.grad,
        c: &q.c,
        jac: &q.jac,
        csr: &csr,
        gl: &q.gl,
        gu: &q.gu,
        x: &q.x,
        xl: &q.xl,
        xu: &q.xu,
        radius: q.radius,
        time_left: 600.0,
    };
    let dense_of = |h: &Model| match h {
        Model::Dense(_) => None,
        Model::Sparse(sp) => Some(Model::Dense(sp.to_dense())),
    };
    let sol = match cand {
        Candidate::ActiveSet { warm } | Candidate::Blocks { warm } => {
            let blocks = matches!(cand, Candidate::Blocks { .. });
            let ws = if warm { q.warm_set() } else { Vec::new() };
            let dense = dense_of(&h);
            let d = QpData {
                h: dense.as_ref().unwrap_or(&h),
                ..data
            };
            let solved = active_set::solve(&d, q.m, &ws, blocks, &q.lambda0);
            solved.result.map(|(s, _)| s).map_err(|e| format!("{e:?}"))
        }
        Candidate::Ipm => {
            let sp = match &h {
                Model::Dense(hd) => ipm::sparse_of(hd, q.n),
                Model::Sparse(s) => Model::Sparse(s.clone()),
            };
            let d = QpData { h: &sp, ..data };
            generate(&d, q.m, q.rows.clone(), |rows| {
                ipm::solve(&d, rows).map_err(|e| format!("{e:?}"))
            })
        }
        Candidate::Clarabel { nu } => generate(&data, q.m, q.rows.clone(), |rows| {
            elastic::solve(&data, rows, nu, q.m, false)
        }),
        Candidate::Elastic => {
            let d = QpData {
                radius: data.radius.min(q.elastic_radius),
                ..data
            };
            let r = 1.01 * d.radius;
            let mut rows = q.rows.clone();
            if r.is_finite() {
                rows.retain(|&i| within_reach(&csr, &q.jac, i, q.c[i], (q.gl[i], q.gu[i]), r));
            }
            generate(&d, q.m, rows, |rows| {
                elastic::solve(&d, rows, q.nu, q.m, false)
            })
        }
    }?;
    Ok(measure(&data, sol))
}

/// The measures of `sol` over every row of `q`.
fn measure(q: &QpData<'_>, sol: QpSol) -> Replayed {
    let lin_viol = (0..q.gl.len())
        .map(|i| row_viol(q.c[i] + q.csr.row_dot(i, q.jac, &sol.d), q.gl[i], q.gu[i]))
        .sum();
    let gd: f64 = q.grad.iter().zip(&sol.d).map(|(a, b)| a * b).sum();
    Replayed {
        value: 0.5 * q.h.quad(&sol.d) + gd,
        lin_viol,
        iterations: sol.iterations,
        lambda_max: crate::eval::norm_inf(&sol.lambda),
        elastic: sol.elastic,
        d: sol.d,
    }
}

/// Row generation for a replay: solve over `rows`, add the rows the step
/// violates, until none is.
fn generate(
    q: &QpData<'_>,
    m: usize,
    mut rows: Vec<usize>,
    mut solve: impl FnMut(&[usize]) -> Result<QpSol, String>,
) -> Result<QpSol, String> {
    let mut in_qp = vec![false; m];
    for &i in &rows {
        in_qp[i] = true;
    }
    loop {
        let sol = solve(&rows)?;
        let mut added = false;
        for i in 0..m {
            if in_qp[i] || (!q.gl[i].is_finite() && !q.gu[i].is_finite()) {
                continue;
            }
            let v = q.c[i] + q.csr.row_dot(i, q.jac, &sol.d);
            if row_viol(v, q.gl[i], q.gu[i]) > 1e-12 * (1.0 + v.abs()) {
                in_qp[i] = true;
                added = true;
            }
        }
        if !added {
            return Ok(sol);
        }
        rows = (0..m).filter(|&i| in_qp[i]).collect();
    }
}

/// What [`SqpRun::record_qp`] writes besides the iterate's data.
pub(in crate::sqp) struct Taken<'a> {
    pub(in crate::sqp) h: &'a Model,
    pub(in crate::sqp) grad: &'a [f64],
    pub(in crate::sqp) c: &'a [f64],
    pub(in crate::sqp) rows: Vec<usize>,
    pub(in crate::sqp) warm: Vec<Con>,
    pub(in crate::sqp) nu: f64,
    pub(in crate::sqp) try_plain: bool,
    pub(in crate::sqp) before: BTreeMap<String, u64>,
    pub(in crate::sqp) seconds: f64,
}

impl SqpRun<'_> {
    /// Write the QP just solved (`t`, its result `r`) when the recorder
    /// keeps it.
    pub(in crate::sqp) fn record_qp(&mut self, t: Taken<'_>, r: &Result<QpSol, String>) {
        let after = self.obs.borrow().counters.counts.clone();
        let route: BTreeMap<String, u64> = after
            .iter()
            .filter(|(k, _)| k.contains("qp") && k.as_str() != "qp_solves")
            .map(|(k, &v)| (k.clone(), v - t.before.get(k).copied().unwrap_or(0)))
            .filter(|&(_, v)| v > 0)
            .collect();
        let rec = &mut self.qp.record;
        let k = rec.count;
        rec.count += 1;
        let plain_first = route.len() == 1 || (route.len() == 2 && route.contains_key("block_qps"));
        if !k.is_multiple_of(rec.every) && plain_first && r.is_ok() {
            return;
        }
        let Some(dir) = rec.dir.clone() else {
            return;
        };
        let path = dir.join(format!(
            "qp-{}-{:03}-{k:05}.cbor",
            std::process::id(),
            rec.solve
        ));
        let js = self.nlp.jacobian_structure();
        let (gl, gu) = self.nlp.con_bounds();
        let (xl, xu) = self.nlp.var_bounds();
        let h = match t.h {
            Model::Dense(h) => (0..self.n * self.n)
                .filter(|&p| h[p] != 0.0)
                .map(|p| ((p / self.n) as u32, (p % self.n) as u32, h[p]))
                .collect(),
            Model::Sparse(sp) => (0..self.n)
                .flat_map(|c| (sp.col_ptr[c]..sp.col_ptr[c + 1]).map(move |p| (p, c)))
                .map(|(p, c)| (sp.row_idx[p] as u32, c as u32, sp.val[p]))
                .collect(),
        };
        let warm = t.warm.iter().map(|c| match *c {
            Con::Row(i, s) => (true, i, s),
            Con::Var(j, s) => (false, j, s),
        });
        let q = RecordedQp {
            n: self.n,
            m: self.m,
            sparse: matches!(t.h, Model::Sparse(_)),
            h,
            grad: t.grad.to_vec(),
            c: t.c.to_vec(),
            jac_rows: js.rows.clone(),
            jac_cols: js.cols.clone(),
            jac: self.jac.clone(),
            gl: gl.to_vec(),
            gu: gu.to_vec(),
            x: self.x.clone(),
            xl: xl.to_vec(),
            xu: xu.to_vec(),
            radius: self.tr_radius,
            elastic_radius: self.opts.elastic_radius,
            rows: t.rows,
            warm: warm.collect(),
            lambda0: self.lambda.clone(),
            nu: t.nu,
            try_plain: t.try_plain,
            route,
            seconds: t.seconds,
            solved: r.is_ok(),
            elastic: r.as_ref().is_ok_and(|s| s.elastic),
        };
        // (a debugging aid: a file that cannot be written is skipped)
        let _ = std::fs::create_dir_all(&dir);
        if let Ok(file) = std::fs::File::create(path) {
            let _ = ciborium::into_writer(&q, std::io::BufWriter::new(file));
        }
    }
}
