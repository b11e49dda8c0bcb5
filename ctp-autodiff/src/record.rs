//! A [`Problem`] recorded as one expression graph ([`Recorded`]): every
//! term's kernel evaluated once with the recording scalar of
//! [`crate::trace`] at the problem's starting point. The graph is what the
//! export writes ([`crate::nl`]); [`Recorded::eval`] evaluates it with any
//! scalar, which is how tests hold it to the problem's own values and
//! derivatives.

use crate::nlp::Nlp;
use crate::problem::{Problem, RowSpec, VarSpec};
use crate::term::Scalar;
use crate::trace::{self, Arg, Node, Traced};
use thiserror::Error;

/// Why a problem could not be recorded: the term, and what it does.
#[derive(Debug, Error, PartialEq)]
pub enum RecordError {
    /// A kernel not written over the scalar type.
    #[error(
        "term `{term}` is not written over the scalar type, so it cannot be recorded for export"
    )]
    NotGeneric {
        /// Term label.
        term: String,
    },
    /// A term that branches on the value of its variables.
    #[error("term `{term}` branches on the value of its variables (it reads a value or compares two scalars instead of ctp_autodiff::trace::select_less), so its recording would hold at the start only; it is not exported")]
    Branches {
        /// Term label.
        term: String,
    },
    /// An operation without an expression node.
    #[error("term `{term}` uses {op}, which has no expression node; it is not exported")]
    Unsupported {
        /// Term label.
        term: String,
        /// The operation.
        op: &'static str,
    },
    /// A non-finite constant in a row's expression.
    #[error("term `{term}` has a non-finite constant in its expression (it reads an input it does not declare, or divides by zero); it is not exported")]
    NonFinite {
        /// Term label.
        term: String,
    },
    /// The recording disagrees with the term's own value at the start.
    #[error("term `{term}`: its recorded expression gives {traced} at the start, its own evaluation {own}")]
    Mismatch {
        /// Term label.
        term: String,
        /// Value of the recording.
        traced: f64,
        /// Value of the kernel.
        own: f64,
    },
}

/// The recorded NLP: `min sum objective   s.t.   rows within their
/// bounds, variables within theirs`, as expressions over one node arena
/// whose first `vars.len()` nodes are the variables.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The graph (topologically ordered: arguments come first).
    pub nodes: Vec<Node>,
    /// The objective terms (label, expression), summed in order.
    pub objective: Vec<(String, Arg)>,
    /// One expression per constraint row.
    pub rows: Vec<Arg>,
    /// Variables: names, bounds, start.
    pub vars: Vec<VarSpec>,
    /// Rows: names and bounds.
    pub row_specs: Vec<RowSpec>,
    /// Largest discrepancy between a recorded row (or objective term) and
    /// the term's own value at the start, `|a - b| / max(1, |b|)`.
    pub value_gap: f64,
}

/// Relative tolerance of the start-point comparison of [`Problem::record`]
/// (the recording computes the same operations, except where a term hands
/// an exact function to the tape, e.g. [`trace::atan2`]).
const VALUE_TOL: f64 = 1e-9;

fn gap(traced: f64, own: f64) -> f64 {
    if traced.is_nan() && own.is_nan() {
        return 0.0;
    }
    let g = (traced - own).abs() / own.abs().max(1.0);
    if g.is_nan() {
        f64::INFINITY
    } else {
        g
    }
}

fn finite_args(n: &Node) -> bool {
    let ok = |a: &Arg| !matches!(a, Arg::Const(c) if !c.is_finite());
    match n {
        Node::Var(_) => true,
        Node::F1(_, a) => ok(a),
        Node::F2(_, a, b) => ok(a) && ok(b),
        Node::IfLess(a, b, t, e) => ok(a) && ok(b) && ok(t) && ok(e),
    }
}

impl Problem {
    /// Record every term at the starting point ([`crate::trace`]). Fails,
    /// naming the term, for a term that cannot be recorded exactly: not
    /// generic over the scalar, branching on a value, an operation without
    /// a node, a non-finite constant, or a recording that disagrees with
    /// the term's own value at the start.
    pub fn record(&self) -> Result<Recorded, RecordError> {
        let x0 = self.initial_point().to_vec();
        let x = trace::start(&x0);
        let result = self.record_blocks(&x, &x0);
        let tape = trace::finish();
        let (objective, rows, value_gap) = result?;
        Ok(Recorded {
            nodes: tape.nodes,
            objective,
            rows,
            vars: self.var_specs().to_vec(),
            row_specs: self.row_specs().to_vec(),
            value_gap,
        })
    }

    #[allow(clippy::type_complexity)]
    fn record_blocks(
        &self,
        x: &[Traced],
        x0: &[f64],
    ) -> Result<(Vec<(String, Arg)>, Vec<Arg>, f64), RecordError> {
        let (obj, cons) = self.blocks();
        let mut worst = 0.0f64;
        let mut objective = Vec::with_capacity(obj.len());
        let mut rows = vec![Arg::Const(f64::NAN); self.num_cons()];
        let blocks = obj
            .iter()
            .map(|&(k, l)| (k, l, None))
            .chain(cons.iter().map(|&(k, l, r)| (k, l, Some(r))));
        let mut out = Vec::new();
        let mut own = Vec::new();
        let mut seen = x.len();
        for (kernel, label, row0) in blocks {
            let m = kernel.outputs();
            out.clear();
            out.resize(m, Traced::constant(f64::NAN));
            let term = || label.to_string();
            if !kernel.record(x, &mut out) {
                return Err(RecordError::NotGeneric { term: term() });
            }
            let flags = trace::take_flags();
            if let Some(op) = flags.unsupported {
                return Err(RecordError::Unsupported { term: term(), op });
            }
            if flags.observed {
                return Err(RecordError::Branches { term: term() });
            }
            let fresh = trace::with_nodes(|nodes| {
                let ok = nodes.get(seen..).unwrap_or(&[]).iter().all(finite_args);
                seen = nodes.len();
                ok
            });
            if !fresh
                || out
                    .iter()
                    .any(|o| matches!(o.arg(), Arg::Const(c) if !c.is_finite()))
            {
                return Err(RecordError::NonFinite { term: term() });
            }
            own.clear();
            own.resize(m, 0.0);
            kernel.value(x0, &mut own);
            for (t, &o) in out.iter().zip(&own) {
                let g = gap(t.value(), o);
                if g > VALUE_TOL {
                    return Err(RecordError::Mismatch {
                        term: term(),
                        traced: t.value(),
                        own: o,
                    });
                }
                worst = worst.max(g);
            }
            match row0 {
                None => objective.push((label.to_string(), out[0].arg())),
                Some(r0) => {
                    for (i, t) in out.iter().enumerate() {
                        rows[r0 + i] = t.arg();
                    }
                }
            }
        }
        Ok((objective, rows, worst))
    }
}

impl Recorded {
    /// Number of variables.
    pub fn num_vars(&self) -> usize {
        self.vars.len()
    }

    /// The value of every node at `x` (any scalar: `f64`, or dual numbers
    /// for derivatives).
    pub fn node_values<S: Scalar>(&self, x: &[S]) -> Vec<S> {
        eval_nodes(&self.nodes, x)
    }

    /// Objective and constraint rows at `x`.
    pub fn eval<S: Scalar>(&self, x: &[S]) -> (S, Vec<S>) {
        let v = self.node_values(x);
        let get = |a: &Arg| arg_value(&v, a);
        let mut f = S::from(0.0);
        for (_, a) in &self.objective {
            f += get(a);
        }
        (f, self.rows.iter().map(get).collect())
    }
}

/// The value of an argument given the node values.
pub fn arg_value<S: Scalar>(v: &[S], a: &Arg) -> S {
    match *a {
        Arg::Node(i) => v[i as usize],
        Arg::Const(c) => S::from(c),
    }
}

/// Evaluate a node arena (arguments before their users) at `x`, the values
/// of the [`Node::Var`] nodes.
pub fn eval_nodes<S: Scalar>(nodes: &[Node], x: &[S]) -> Vec<S> {
    let mut v: Vec<S> = Vec::with_capacity(nodes.len());
    for n in nodes {
        let val = {
            let get = |a: &Arg| arg_value(&v, a);
            match n {
                Node::Var(i) => x[*i as usize],
                Node::F1(f, a) => f.eval(get(a)),
                Node::F2(f, a, b) => {
                    let bc = match b {
                        Arg::Const(c) => Some(*c),
                        Arg::Node(_) => None,
                    };
                    f.eval(get(a), get(b), bc)
                }
                Node::IfLess(a, b, t, e) => {
                    if get(a).real() < get(b).real() {
                        get(t)
                    } else {
                        get(e)
                    }
                }
            }
        };
        v.push(val);
    }
    v
}
