//! Assembling terms into a sparse [`Nlp`].

use crate::nlp::{Nlp, Sparsity};
use crate::term::{Kernel, LinearBlock, LinearTerm, Term, TermBlock};
use std::collections::HashMap;
use thiserror::Error;

/// Problems found while building.
#[derive(Debug, Error, PartialEq)]
pub enum BuildError {
    /// A term names a variable that does not exist.
    #[error("term `{term}` reads variable {var}, but the problem has only {n} variables")]
    UnknownVariable {
        /// Term label.
        term: String,
        /// Offending index.
        var: usize,
        /// Number of variables.
        n: usize,
    },
    /// A term names the same variable twice.
    #[error("term `{term}` reads variable {var} ({name}) twice")]
    DuplicateVariable {
        /// Term label.
        term: String,
        /// Offending index.
        var: usize,
        /// Its name.
        name: String,
    },
    /// The row specs do not match the term's outputs.
    #[error("term `{term}` has {outputs} rows but {given} row specs were given")]
    RowCount {
        /// Term label.
        term: String,
        /// Term outputs.
        outputs: usize,
        /// Specs given.
        given: usize,
    },
    /// A bound pair is inverted or NaN.
    #[error("{what} `{name}` has bounds [{lo}, {hi}]")]
    BadBounds {
        /// "variable" or "row".
        what: &'static str,
        /// Name.
        name: String,
        /// Lower.
        lo: f64,
        /// Upper.
        hi: f64,
    },
    /// An objective term with more than one output.
    #[error("objective term `{term}` must have exactly one row, has {outputs}")]
    ObjectiveRows {
        /// Term label.
        term: String,
        /// Outputs.
        outputs: usize,
    },
}

/// A decision variable: name, bounds, start value.
#[derive(Clone, Debug, PartialEq)]
pub struct VarSpec {
    /// Name, e.g. `UCAV1.P[3].x`.
    pub name: String,
    /// Lower bound (may be `-inf`).
    pub lo: f64,
    /// Upper bound (may be `inf`).
    pub hi: f64,
    /// Initial value.
    pub start: f64,
}

/// A constraint row: name and bounds (`lo == hi` for an equality).
#[derive(Clone, Debug, PartialEq)]
pub struct RowSpec {
    /// Name, e.g. `UCAV2.n_h[17]`.
    pub name: String,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

impl RowSpec {
    /// `lo <= row <= hi`.
    pub fn range(name: impl Into<String>, lo: f64, hi: f64) -> Self {
        Self {
            name: name.into(),
            lo,
            hi,
        }
    }
    /// `row == v`.
    pub fn eq(name: impl Into<String>, v: f64) -> Self {
        Self::range(name, v, v)
    }
    /// `row >= lo`.
    pub fn ge(name: impl Into<String>, lo: f64) -> Self {
        Self::range(name, lo, f64::INFINITY)
    }
    /// `row <= hi`.
    pub fn le(name: impl Into<String>, hi: f64) -> Self {
        Self::range(name, f64::NEG_INFINITY, hi)
    }
}

struct ConBlock {
    kernel: Box<dyn Kernel>,
    label: String,
    row0: usize,
    jac0: usize,
    hess_map: Vec<usize>,
}

struct ObjBlock {
    kernel: Box<dyn Kernel>,
    label: String,
    hess_map: Vec<usize>,
}

/// Collects variables, objective terms and constraint terms.
#[derive(Default)]
pub struct ProblemBuilder {
    vars: Vec<VarSpec>,
    rows: Vec<RowSpec>,
    obj: Vec<(Box<dyn Kernel>, String)>,
    cons: Vec<(Box<dyn Kernel>, String, usize)>,
    errors: Vec<BuildError>,
}

fn check_bounds(what: &'static str, name: &str, lo: f64, hi: f64) -> Result<(), BuildError> {
    if lo.is_nan() || hi.is_nan() || lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
        Err(BuildError::BadBounds {
            what,
            name: name.to_string(),
            lo,
            hi,
        })
    } else {
        Ok(())
    }
}

impl ProblemBuilder {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a variable; returns its index.
    pub fn add_var(&mut self, spec: VarSpec) -> usize {
        if let Err(e) = check_bounds("variable", &spec.name, spec.lo, spec.hi) {
            self.errors.push(e);
        }
        self.vars.push(spec);
        self.vars.len() - 1
    }

    /// Number of variables so far.
    pub fn num_vars(&self) -> usize {
        self.vars.len()
    }

    /// Number of constraint rows so far.
    pub fn num_rows(&self) -> usize {
        self.rows.len()
    }

    fn check_vars(&mut self, label: &str, vars: &[usize]) -> bool {
        let n = self.vars.len();
        for (a, &v) in vars.iter().enumerate() {
            if v >= n {
                self.errors.push(BuildError::UnknownVariable {
                    term: label.into(),
                    var: v,
                    n,
                });
                return false;
            }
            if vars[..a].contains(&v) {
                self.errors.push(BuildError::DuplicateVariable {
                    term: label.into(),
                    var: v,
                    name: self.vars[v].name.clone(),
                });
                return false;
            }
        }
        true
    }

    /// Add a one-row objective term reading `vars`.
    pub fn add_objective<T: Term<N>, const N: usize>(
        &mut self,
        label: impl Into<String>,
        term: T,
        vars: [usize; N],
    ) {
        let outputs = term.outputs();
        self.push_objective(
            label.into(),
            outputs,
            || Box::new(TermBlock::new(term, vars)),
            &vars,
        );
    }

    /// Add a one-row objective [`LinearTerm`] reading `vars` (differentiated
    /// through its `K` inputs).
    pub fn add_linear_objective<T: LinearTerm<N, K>, const N: usize, const K: usize>(
        &mut self,
        label: impl Into<String>,
        term: T,
        vars: [usize; N],
    ) {
        let outputs = term.outputs();
        self.push_objective(
            label.into(),
            outputs,
            || Box::new(LinearBlock::new(term, vars)),
            &vars,
        );
    }

    /// Add a one-row objective given as a bound [`Kernel`] (what the
    /// declared-term layer of ctp-model builds).
    pub fn add_kernel_objective(&mut self, label: impl Into<String>, kernel: Box<dyn Kernel>) {
        let outputs = kernel.outputs();
        let vars = kernel.vars().to_vec();
        self.push_objective(label.into(), outputs, || kernel, &vars);
    }

    /// Add a constraint given as a bound [`Kernel`], one [`RowSpec`] per
    /// output. Returns the index of its first row.
    pub fn add_kernel_constraint(
        &mut self,
        label: impl Into<String>,
        kernel: Box<dyn Kernel>,
        rows: Vec<RowSpec>,
    ) -> usize {
        let outputs = kernel.outputs();
        let vars = kernel.vars().to_vec();
        self.push_constraint(label.into(), outputs, || kernel, &vars, rows)
    }

    fn push_objective(
        &mut self,
        label: String,
        outputs: usize,
        block: impl FnOnce() -> Box<dyn Kernel>,
        vars: &[usize],
    ) {
        if outputs != 1 {
            self.errors.push(BuildError::ObjectiveRows {
                term: label,
                outputs,
            });
            return;
        }
        if self.check_vars(&label, vars) {
            self.obj.push((block(), label));
        }
    }

    /// Add a constraint term reading `vars`, one [`RowSpec`] per output.
    /// Returns the index of its first row.
    pub fn add_constraint<T: Term<N>, const N: usize>(
        &mut self,
        label: impl Into<String>,
        term: T,
        vars: [usize; N],
        rows: Vec<RowSpec>,
    ) -> usize {
        let outputs = term.outputs();
        self.push_constraint(
            label.into(),
            outputs,
            || Box::new(TermBlock::new(term, vars)),
            &vars,
            rows,
        )
    }

    /// Add a constraint [`LinearTerm`] reading `vars` (differentiated
    /// through its `K` inputs), one [`RowSpec`] per output. Returns the index
    /// of its first row.
    pub fn add_linear_constraint<T: LinearTerm<N, K>, const N: usize, const K: usize>(
        &mut self,
        label: impl Into<String>,
        term: T,
        vars: [usize; N],
        rows: Vec<RowSpec>,
    ) -> usize {
        let outputs = term.outputs();
        self.push_constraint(
            label.into(),
            outputs,
            || Box::new(LinearBlock::new(term, vars)),
            &vars,
            rows,
        )
    }

    fn push_constraint(
        &mut self,
        label: String,
        outputs: usize,
        block: impl FnOnce() -> Box<dyn Kernel>,
        vars: &[usize],
        rows: Vec<RowSpec>,
    ) -> usize {
        let row0 = self.rows.len();
        if outputs != rows.len() {
            self.errors.push(BuildError::RowCount {
                term: label,
                outputs,
                given: rows.len(),
            });
            return row0;
        }
        for r in &rows {
            if let Err(e) = check_bounds("row", &r.name, r.lo, r.hi) {
                self.errors.push(e);
            }
        }
        if self.check_vars(&label, vars) {
            self.rows.extend(rows);
            self.cons.push((block(), label, row0));
        }
        row0
    }

    /// Fix the sparsity patterns and produce the [`Problem`].
    pub fn build(self) -> Result<Problem, BuildError> {
        if let Some(e) = self.errors.into_iter().next() {
            return Err(e);
        }
        let n = self.vars.len();
        // Hessian pattern: union of every block's lower triangle, positions in
        // order of first appearance. A dense index of the lower triangle for
        // up to 2048 variables (16 MiB at most), a hash map beyond.
        const DENSE_MAX: usize = 2048;
        let mut hdense: Vec<u32> = if n <= DENSE_MAX {
            vec![u32::MAX; n * (n + 1) / 2]
        } else {
            Vec::new()
        };
        let mut hpos: HashMap<(usize, usize), usize> = HashMap::new();
        let mut hess = Sparsity::default();
        let mut map_block = |vars: &[usize], hess: &mut Sparsity| -> Vec<usize> {
            let mut map = Vec::with_capacity(vars.len() * (vars.len() + 1) / 2);
            for a in 0..vars.len() {
                for b in 0..=a {
                    let (r, c) = if vars[a] >= vars[b] {
                        (vars[a], vars[b])
                    } else {
                        (vars[b], vars[a])
                    };
                    let next = hess.rows.len();
                    let k = if n <= DENSE_MAX {
                        let slot = &mut hdense[r * (r + 1) / 2 + c];
                        if *slot == u32::MAX {
                            *slot = next as u32;
                        }
                        *slot as usize
                    } else {
                        *hpos.entry((r, c)).or_insert(next)
                    };
                    if k == next {
                        hess.rows.push(r);
                        hess.cols.push(c);
                    }
                    map.push(k);
                }
            }
            map
        };
        let obj: Vec<ObjBlock> = self
            .obj
            .into_iter()
            .map(|(kernel, label)| {
                let hess_map = if kernel.linear() {
                    Vec::new()
                } else {
                    map_block(kernel.vars(), &mut hess)
                };
                ObjBlock {
                    kernel,
                    label,
                    hess_map,
                }
            })
            .collect();
        let mut jac = Sparsity::default();
        let jac_nnz: usize = self
            .cons
            .iter()
            .map(|(k, _, _)| k.outputs() * k.vars().len())
            .sum();
        jac.rows.reserve_exact(jac_nnz);
        jac.cols.reserve_exact(jac_nnz);
        let cons: Vec<ConBlock> = self
            .cons
            .into_iter()
            .map(|(kernel, label, row0)| {
                let jac0 = jac.rows.len();
                for i in 0..kernel.outputs() {
                    for &v in kernel.vars() {
                        jac.rows.push(row0 + i);
                        jac.cols.push(v);
                    }
                }
                let hess_map = if kernel.linear() {
                    Vec::new()
                } else {
                    map_block(kernel.vars(), &mut hess)
                };
                ConBlock {
                    kernel,
                    label,
                    row0,
                    jac0,
                    hess_map,
                }
            })
            .collect();
        let max_vars = obj
            .iter()
            .map(|b| b.kernel.vars().len())
            .chain(cons.iter().map(|b| b.kernel.vars().len()))
            .max()
            .unwrap_or(0);
        let max_out = cons
            .iter()
            .map(|b| b.kernel.outputs())
            .max()
            .unwrap_or(1)
            .max(1);
        let x_l = self.vars.iter().map(|v| v.lo).collect();
        let x_u = self.vars.iter().map(|v| v.hi).collect();
        let x0 = self.vars.iter().map(|v| v.start).collect();
        let g_l = self.rows.iter().map(|r| r.lo).collect();
        let g_u = self.rows.iter().map(|r| r.hi).collect();
        Ok(Problem {
            n,
            vars: self.vars,
            rows: self.rows,
            x_l,
            x_u,
            x0,
            g_l,
            g_u,
            obj,
            cons,
            jac,
            hess,
            max_vars,
            max_out,
        })
    }
}

/// An objective term as a recording walks it: kernel and label.
pub(crate) type ObjRef<'a> = (&'a dyn Kernel, &'a str);
/// A constraint term: kernel, label and first row.
pub(crate) type ConRef<'a> = (&'a dyn Kernel, &'a str, usize);

/// An assembled problem: terms bound to variables, with fixed sparsity.
pub struct Problem {
    n: usize,
    vars: Vec<VarSpec>,
    rows: Vec<RowSpec>,
    x_l: Vec<f64>,
    x_u: Vec<f64>,
    x0: Vec<f64>,
    g_l: Vec<f64>,
    g_u: Vec<f64>,
    obj: Vec<ObjBlock>,
    cons: Vec<ConBlock>,
    jac: Sparsity,
    hess: Sparsity,
    max_vars: usize,
    max_out: usize,
}

/// Per-call scratch on the stack when small, else on the heap once.
const STACK: usize = 4096;

fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    if len <= STACK {
        let mut buf = [0.0f64; STACK];
        f(&mut buf[..len])
    } else {
        let mut buf = vec![0.0; len];
        f(&mut buf)
    }
}

impl Problem {
    /// Variable specs.
    pub fn var_specs(&self) -> &[VarSpec] {
        &self.vars
    }
    /// Row specs.
    pub fn row_specs(&self) -> &[RowSpec] {
        &self.rows
    }
    /// Replace the starting point (warm start).
    pub fn set_initial_point(&mut self, x0: &[f64]) {
        self.x0.copy_from_slice(x0);
    }
    /// The objective terms (kernel, label) and the constraint terms
    /// (kernel, label, first row), in order: what a recording walks.
    pub(crate) fn blocks(&self) -> (Vec<ObjRef<'_>>, Vec<ConRef<'_>>) {
        let obj = self
            .obj
            .iter()
            .map(|b| (&*b.kernel, b.label.as_str()))
            .collect();
        let cons = self
            .cons
            .iter()
            .map(|b| (&*b.kernel, b.label.as_str(), b.row0))
            .collect();
        (obj, cons)
    }
    /// Number of objective terms and constraint terms.
    pub fn num_terms(&self) -> (usize, usize) {
        (self.obj.len(), self.cons.len())
    }
    /// Labels of the terms (objective first).
    pub fn term_labels(&self) -> impl Iterator<Item = &str> {
        self.obj
            .iter()
            .map(|b| b.label.as_str())
            .chain(self.cons.iter().map(|b| b.label.as_str()))
    }
    /// Value of each objective term at `x`, by label.
    pub fn objective_terms(&self, x: &[f64]) -> Vec<(String, f64)> {
        self.obj
            .iter()
            .map(|b| {
                let mut v = [0.0];
                b.kernel.value(x, &mut v);
                (b.label.clone(), v[0])
            })
            .collect()
    }
}

impl Problem {
    /// The labels of the terms whose value, Jacobian or Hessian (all row
    /// weights 1) is not finite at `x`, with what failed: for error
    /// messages that name the rows, and for recovering from a bad start.
    pub fn non_finite_terms(&self, x: &[f64]) -> Vec<(String, &'static str)> {
        self.non_finite(x, true)
    }

    /// [`Problem::non_finite_terms`] for values and first derivatives only:
    /// a Hessian of every row (all weights 1) costs several times the
    /// Jacobian, and far more than the Hessian a solver evaluates (rows
    /// without a multiplier are skipped there).
    pub fn non_finite_first_order(&self, x: &[f64]) -> Vec<(String, &'static str)> {
        self.non_finite(x, false)
    }

    fn non_finite(&self, x: &[f64], second: bool) -> Vec<(String, &'static str)> {
        let mut bad = Vec::new();
        let mut val = vec![0.0; self.max_out.max(1)];
        let mut jac = vec![0.0; self.max_out.max(1) * self.max_vars.max(1)];
        let mut h = vec![0.0; self.max_vars * (self.max_vars + 1) / 2];
        let ones = vec![1.0; self.max_out.max(1)];
        let blocks = self
            .obj
            .iter()
            .map(|b| (&b.kernel, &b.label))
            .chain(self.cons.iter().map(|b| (&b.kernel, &b.label)));
        for (k, label) in blocks {
            let (m, n) = (k.outputs(), k.vars().len());
            k.jacobian(x, &mut val[..m], &mut jac[..m * n]);
            let what = if val[..m].iter().any(|v| !v.is_finite()) {
                Some("value")
            } else if jac[..m * n].iter().any(|v| !v.is_finite()) {
                Some("first derivative")
            } else if !second {
                None
            } else {
                let hl = &mut h[..n * (n + 1) / 2];
                hl.fill(0.0);
                k.hessian_add(x, &ones[..m], hl);
                hl.iter()
                    .any(|v| !v.is_finite())
                    .then_some("second derivative")
            };
            if let Some(w) = what {
                bad.push((label.clone(), w));
            }
        }
        bad
    }

    /// Time one Hessian evaluation term by term (all weights 1), summed by
    /// term kind: the label up to its first `[` with the leading
    /// `NAME.` kept, e.g. `UCAV1.envelope`. For profiling and `ctp bench`.
    pub fn profile_hessian(&self, x: &[f64]) -> Vec<(String, f64, usize)> {
        let mut acc: Vec<(String, f64, usize)> = Vec::new();
        let mut h = vec![0.0; self.max_vars * (self.max_vars + 1) / 2];
        let ones = vec![1.0; self.max_out];
        let blocks = self
            .obj
            .iter()
            .map(|b| (&b.kernel, &b.label))
            .chain(self.cons.iter().map(|b| (&b.kernel, &b.label)));
        for (k, label) in blocks {
            let kind = label.split('[').next().unwrap_or(label).to_string();
            let t = std::time::Instant::now();
            k.hessian_add(x, &ones[..k.outputs()], &mut h);
            let dt = t.elapsed().as_secs_f64();
            match acc.iter_mut().find(|(n, _, _)| *n == kind) {
                Some(e) => {
                    e.1 += dt;
                    e.2 += 1;
                }
                None => acc.push((kind, dt, 1)),
            }
        }
        acc
    }
}

impl Nlp for Problem {
    fn num_vars(&self) -> usize {
        self.n
    }
    fn num_cons(&self) -> usize {
        self.rows.len()
    }
    fn var_bounds(&self) -> (&[f64], &[f64]) {
        (&self.x_l, &self.x_u)
    }
    fn con_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_l, &self.g_u)
    }
    fn initial_point(&self) -> &[f64] {
        &self.x0
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let mut f = 0.0;
        for b in &self.obj {
            let mut v = [0.0];
            b.kernel.value(x, &mut v);
            f += v[0];
        }
        f
    }
    fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        grad.fill(0.0);
        with_scratch(self.max_vars, |jac| {
            for b in &self.obj {
                let nv = b.kernel.vars().len();
                let mut v = [0.0];
                b.kernel.jacobian(x, &mut v, &mut jac[..nv]);
                for (k, &i) in b.kernel.vars().iter().enumerate() {
                    grad[i] += jac[k];
                }
            }
        })
    }
    fn constraints(&self, x: &[f64], g: &mut [f64]) {
        for b in &self.cons {
            let m = b.kernel.outputs();
            b.kernel.value(x, &mut g[b.row0..b.row0 + m]);
        }
    }
    fn jacobian_structure(&self) -> &Sparsity {
        &self.jac
    }
    fn jacobian_values(&self, x: &[f64], vals: &mut [f64]) {
        with_scratch(self.max_out, |out| {
            for b in &self.cons {
                let m = b.kernel.outputs();
                let len = m * b.kernel.vars().len();
                b.kernel
                    .jacobian(x, &mut out[..m], &mut vals[b.jac0..b.jac0 + len]);
            }
        })
    }
    fn hessian_structure(&self) -> &Sparsity {
        &self.hess
    }
    fn hessian_values(&self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) {
        vals.fill(0.0);
        let tri = self.max_vars * (self.max_vars + 1) / 2;
        with_scratch(tri, |h| {
            if sigma != 0.0 {
                for b in self.obj.iter().filter(|b| !b.hess_map.is_empty()) {
                    let len = b.hess_map.len();
                    h[..len].fill(0.0);
                    b.kernel.hessian_add(x, &[sigma], &mut h[..len]);
                    for (k, &p) in b.hess_map.iter().enumerate() {
                        vals[p] += h[k];
                    }
                }
            }
            for b in self.cons.iter().filter(|b| !b.hess_map.is_empty()) {
                let w = &lambda[b.row0..b.row0 + b.kernel.outputs()];
                if w.iter().all(|&l| l == 0.0) {
                    continue;
                }
                let len = b.hess_map.len();
                h[..len].fill(0.0);
                b.kernel.hessian_add(x, w, &mut h[..len]);
                for (k, &p) in b.hess_map.iter().enumerate() {
                    vals[p] += h[k];
                }
            }
        })
    }
    fn var_name(&self, i: usize) -> String {
        self.vars[i].name.clone()
    }
    fn con_name(&self, i: usize) -> String {
        self.rows[i].name.clone()
    }
}
