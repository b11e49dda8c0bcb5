//! Reading a text `.nl` file back ([`read_nl`]) into an expression graph
//! that evaluates with any scalar ([`NlModel::eval`]): how tests hold a
//! written file to the problem it came from, value by value and
//! derivative by derivative. It reads what [`crate::nl::write_nl`] writes
//! and the common subset of Gay's format around it (the header, `V`, `C`,
//! `O`, `x`, `r`, `b`, `k`, `J`, `G`, `d`; the arithmetic, elementary and
//! if-then-else operators); other segments are an error naming the line.

use crate::record::{arg_value, eval_nodes};
use crate::term::Scalar;
use crate::trace::{Arg, Fn1, Fn2, Node};
use thiserror::Error;

/// A file that could not be read: the line and what is wrong.
#[derive(Debug, Error, PartialEq)]
#[error(".nl line {line}: {message}")]
pub struct NlReadError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// A `.nl` file as expressions over its variables (file order).
#[derive(Clone, Debug, Default)]
pub struct NlModel {
    /// Variables.
    pub n: usize,
    /// The graph; its first `n` nodes are the variables.
    pub nodes: Vec<Node>,
    /// Nonlinear part of each constraint.
    pub cons: Vec<Arg>,
    /// Linear part of each constraint (variable, coefficient).
    pub con_linear: Vec<Vec<(usize, f64)>>,
    /// Nonlinear part of the objective.
    pub obj: Arg,
    /// Linear part of the objective.
    pub obj_linear: Vec<(usize, f64)>,
    /// Starting point.
    pub x0: Vec<f64>,
    /// Variable bounds.
    pub var_bounds: Vec<(f64, f64)>,
    /// Constraint bounds.
    pub con_bounds: Vec<(f64, f64)>,
}

impl Default for Arg {
    fn default() -> Self {
        Arg::Const(0.0)
    }
}

impl NlModel {
    /// Objective and constraint values at `x` (file order).
    pub fn eval<S: Scalar>(&self, x: &[S]) -> (S, Vec<S>) {
        let v = eval_nodes(&self.nodes, x);
        let lin = |e: S, l: &[(usize, f64)]| {
            let mut s = e;
            for &(j, c) in l {
                s += x[j] * c;
            }
            s
        };
        let f = lin(arg_value(&v, &self.obj), &self.obj_linear);
        let g = self
            .cons
            .iter()
            .zip(&self.con_linear)
            .map(|(a, l)| lin(arg_value(&v, a), l))
            .collect();
        (f, g)
    }
}

struct Reader<'a> {
    lines: Vec<&'a str>,
    at: usize,
    model: NlModel,
    defined: Vec<Option<Arg>>,
}

impl<'a> Reader<'a> {
    fn err(&self, message: impl Into<String>) -> NlReadError {
        NlReadError {
            line: self.at,
            message: message.into(),
        }
    }
    /// The next line without its comment.
    fn line(&mut self) -> Result<&'a str, NlReadError> {
        let l = *self
            .lines
            .get(self.at)
            .ok_or_else(|| self.err("unexpected end of file"))?;
        self.at += 1;
        Ok(l.split('#').next().unwrap_or("").trim())
    }
    fn nums<T: std::str::FromStr>(&mut self, s: &str) -> Result<Vec<T>, NlReadError> {
        s.split_whitespace()
            .map(|t| t.parse().map_err(|_| self.err(format!("bad number `{t}`"))))
            .collect()
    }
    fn push(&mut self, n: Node) -> Arg {
        self.model.nodes.push(n);
        Arg::Node(self.model.nodes.len() as u32 - 1)
    }
    fn var(&self, i: usize) -> Result<Arg, NlReadError> {
        if i < self.model.n {
            return Ok(Arg::Node(i as u32));
        }
        self.defined
            .get(i - self.model.n)
            .copied()
            .flatten()
            .ok_or_else(|| self.err(format!("variable v{i} used before it is defined")))
    }
    fn expr(&mut self) -> Result<Arg, NlReadError> {
        let l = self.line()?;
        let (head, rest) = l.split_at(l.len().min(1));
        match head {
            "n" => rest
                .trim()
                .parse()
                .map(Arg::Const)
                .map_err(|_| self.err(format!("bad number `{rest}`"))),
            "v" => {
                let i = rest
                    .trim()
                    .parse()
                    .map_err(|_| self.err(format!("bad variable `{rest}`")))?;
                self.var(i)
            }
            "o" => {
                let op: u32 = rest
                    .trim()
                    .parse()
                    .map_err(|_| self.err(format!("bad opcode `{rest}`")))?;
                self.op(op)
            }
            _ => Err(self.err(format!("expected an expression, got `{l}`"))),
        }
    }
    /// A comparison `(a, b, a_first)`: `a < b` is `(a, b, true)`,
    /// `a >= b` is `(a, b, false)`.
    fn comparison(&mut self, op: u32) -> Result<(Arg, Arg, bool), NlReadError> {
        let a = self.expr()?;
        let b = self.expr()?;
        match op {
            22 => Ok((a, b, true)),
            28 => Ok((a, b, false)),
            29 => Ok((b, a, true)),
            23 => Ok((b, a, false)),
            _ => Err(self.err(format!("unsupported comparison o{op}"))),
        }
    }
    fn op(&mut self, op: u32) -> Result<Arg, NlReadError> {
        let f1 = match op {
            16 => Some(Fn1::Neg),
            15 => Some(Fn1::Abs),
            39 => Some(Fn1::Sqrt),
            44 => Some(Fn1::Exp),
            43 => Some(Fn1::Log),
            42 => Some(Fn1::Log10),
            41 => Some(Fn1::Sin),
            46 => Some(Fn1::Cos),
            38 => Some(Fn1::Tan),
            51 => Some(Fn1::Asin),
            53 => Some(Fn1::Acos),
            49 => Some(Fn1::Atan),
            40 => Some(Fn1::Sinh),
            45 => Some(Fn1::Cosh),
            37 => Some(Fn1::Tanh),
            50 => Some(Fn1::Asinh),
            52 => Some(Fn1::Acosh),
            47 => Some(Fn1::Atanh),
            _ => None,
        };
        if let Some(f) = f1 {
            let a = self.expr()?;
            return Ok(self.push(Node::F1(f, a)));
        }
        let f2 = match op {
            0 => Some(Fn2::Add),
            1 => Some(Fn2::Sub),
            2 => Some(Fn2::Mul),
            3 => Some(Fn2::Div),
            5 => Some(Fn2::Pow),
            48 => Some(Fn2::Atan2),
            _ => None,
        };
        if let Some(f) = f2 {
            let a = self.expr()?;
            let b = self.expr()?;
            return Ok(self.push(Node::F2(f, a, b)));
        }
        match op {
            22 | 23 | 28 | 29 => {
                let (a, b, lt) = self.comparison(op)?;
                let (one, zero) = (Arg::Const(1.0), Arg::Const(0.0));
                let (t, e) = if lt { (one, zero) } else { (zero, one) };
                Ok(self.push(Node::IfLess(a, b, t, e)))
            }
            35 => {
                let l = self.line()?;
                let cmp: u32 = l
                    .strip_prefix('o')
                    .and_then(|s| s.trim().parse().ok())
                    .ok_or_else(|| self.err(format!("expected a comparison, got `{l}`")))?;
                let (a, b, lt) = self.comparison(cmp)?;
                let t = self.expr()?;
                let e = self.expr()?;
                let (t, e) = if lt { (t, e) } else { (e, t) };
                Ok(self.push(Node::IfLess(a, b, t, e)))
            }
            54 => {
                let l = self.line()?;
                let k: usize = l
                    .parse()
                    .map_err(|_| self.err(format!("bad count `{l}`")))?;
                let mut s = self.expr()?;
                for _ in 1..k {
                    let b = self.expr()?;
                    s = self.push(Node::F2(Fn2::Add, s, b));
                }
                Ok(s)
            }
            _ => Err(self.err(format!("unsupported operator o{op}"))),
        }
    }
    fn pairs(&mut self, k: usize) -> Result<Vec<(usize, f64)>, NlReadError> {
        (0..k)
            .map(|_| {
                let l = self.line()?;
                let mut it = l.split_whitespace();
                let (Some(a), Some(b)) = (it.next(), it.next()) else {
                    return Err(self.err(format!("expected `index value`, got `{l}`")));
                };
                let i = a
                    .parse()
                    .map_err(|_| self.err(format!("bad index `{a}`")))?;
                let v = b
                    .parse()
                    .map_err(|_| self.err(format!("bad number `{b}`")))?;
                Ok((i, v))
            })
            .collect()
    }
    fn bounds(&mut self, k: usize) -> Result<Vec<(f64, f64)>, NlReadError> {
        let inf = f64::INFINITY;
        (0..k)
            .map(|_| {
                let l = self.line()?;
                let v: Vec<f64> = self.nums(l)?;
                match (v.first().map(|t| *t as i32), &v[1..]) {
                    (Some(0), [lo, hi]) => Ok((*lo, *hi)),
                    (Some(1), [hi]) => Ok((-inf, *hi)),
                    (Some(2), [lo]) => Ok((*lo, inf)),
                    (Some(3), []) => Ok((-inf, inf)),
                    (Some(4), [c]) => Ok((*c, *c)),
                    _ => Err(self.err(format!("bad bound `{l}`"))),
                }
            })
            .collect()
    }
    /// The numbers after the segment letter; at least two (missing ones
    /// are an error).
    fn count(&self, l: &str, skip: usize) -> Result<Vec<usize>, NlReadError> {
        let mut v: Vec<usize> = l[skip..]
            .split_whitespace()
            .map(|t| t.parse().map_err(|_| self.err(format!("bad count `{t}`"))))
            .collect::<Result<_, _>>()?;
        if v.is_empty() {
            return Err(self.err(format!("`{l}` lacks its numbers")));
        }
        v.resize(v.len().max(2), 0);
        Ok(v)
    }
    fn segment(&mut self, l: &'a str) -> Result<(), NlReadError> {
        let (n, m) = (self.model.n, self.model.cons.len());
        match &l[..1] {
            "V" => {
                let c = self.count(l, 1)?;
                let (i, j) = (c[0], c.get(1).copied().unwrap_or(0));
                let lin = self.pairs(j)?;
                let mut e = self.expr()?;
                for (v, coef) in lin {
                    let x = self.var(v)?;
                    let t = self.push(Node::F2(Fn2::Mul, Arg::Const(coef), x));
                    e = self.push(Node::F2(Fn2::Add, e, t));
                }
                let slot = i
                    .checked_sub(n)
                    .filter(|&k| k < self.defined.len())
                    .ok_or_else(|| self.err(format!("defined variable v{i} out of range")))?;
                self.defined[slot] = Some(e);
            }
            "C" => {
                let i = self.count(l, 1)?[0];
                let e = self.expr()?;
                if i >= m {
                    return Err(self.err(format!("constraint {i} out of range")));
                }
                self.model.cons[i] = e;
            }
            "O" => {
                let c = self.count(l, 1)?;
                if c.get(1).copied().unwrap_or(0) != 0 {
                    return Err(self.err("a maximized objective"));
                }
                self.model.obj = self.expr()?;
            }
            "x" | "d" => {
                let k = self.count(l, 1)?[0];
                let p = self.pairs(k)?;
                if &l[..1] == "x" {
                    for (i, v) in p {
                        if i < n {
                            self.model.x0[i] = v;
                        }
                    }
                }
            }
            "r" => self.model.con_bounds = self.bounds(m)?,
            "b" => self.model.var_bounds = self.bounds(n)?,
            "k" => {
                let k = self.count(l, 1)?[0];
                for _ in 0..k {
                    self.line()?;
                }
            }
            "J" => {
                let c = self.count(l, 1)?;
                let p = self.pairs(c[1])?;
                if c[0] >= m {
                    return Err(self.err(format!("constraint {} out of range", c[0])));
                }
                self.model.con_linear[c[0]] = p;
            }
            "G" => {
                let c = self.count(l, 1)?;
                self.model.obj_linear = self.pairs(c[1])?;
            }
            _ => return Err(self.err(format!("unsupported segment `{l}`"))),
        }
        Ok(())
    }
}

/// Read a text `.nl` file (one objective, minimized).
pub fn read_nl(text: &str) -> Result<NlModel, NlReadError> {
    let mut r = Reader {
        lines: text.lines().collect(),
        at: 0,
        model: NlModel::default(),
        defined: Vec::new(),
    };
    let first = r.line()?;
    if !first.starts_with('g') {
        return Err(r.err("not a text .nl file (the first line must start with `g`)"));
    }
    let mut header: Vec<Vec<usize>> = Vec::new();
    for _ in 1..10 {
        let l = r.line()?;
        header.push(r.nums(l)?);
    }
    let size = |row: usize, k: usize| header[row].get(k).copied().unwrap_or(0);
    let (n, m) = (size(0, 0), size(0, 1));
    if size(0, 2) != 1 {
        return Err(r.err("exactly one objective is read"));
    }
    let defined: usize = header[8].iter().sum();
    r.defined = vec![None; defined];
    r.model.n = n;
    r.model.nodes = (0..n as u32).map(Node::Var).collect();
    r.model.cons = vec![Arg::Const(0.0); m];
    r.model.con_linear = vec![Vec::new(); m];
    r.model.x0 = vec![0.0; n];
    r.model.var_bounds = vec![(f64::NEG_INFINITY, f64::INFINITY); n];
    r.model.con_bounds = vec![(f64::NEG_INFINITY, f64::INFINITY); m];
    while r.at < r.lines.len() {
        let l = r.line()?;
        if l.is_empty() {
            continue;
        }
        r.segment(l)?;
    }
    Ok(r.model)
}
