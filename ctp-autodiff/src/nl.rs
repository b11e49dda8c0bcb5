//! A recorded NLP ([`Recorded`]) written as an AMPL `.nl` file in the text
//! format (the "g" header), with the `.row` and `.col` name files: what
//! SNOPT, Knitro, CONOPT, Ipopt's AMPL driver and CasADi's `NlpBuilder`
//! read. Format: D. M. Gay, *Writing .nl Files*, Sandia report
//! SAND2005-7907P (2005); the opcodes are AMPL's (`opcode.hd` of the ASL).
//!
//! Layout, as the format asks: variables ordered nonlinear in both
//! constraints and objective, in constraints only, in the objective only,
//! then linear (each group in the problem's order); nonlinear rows before
//! linear ones. A row or objective term that is affine goes entirely into
//! the `J` / `G` coefficients (its constant into the bounds); a nonlinear
//! row is written whole as its `C` expression, with zero `J` coefficients
//! for its sparsity. A node used more than once becomes a defined variable
//! (`V` segment), classified like AMPL's common expressions (in several
//! rows, in one row, in the objective, in both), so that shared work stays
//! shared in the file.
//!
//! Branches ([`Node::IfLess`]) are written as AMPL's if-then-else (`o35`
//! with an `o22` condition) by default; [`Branches::Products`] writes them
//! as `(a < b) * then + (a >= b) * else` for readers without `o35`
//! (CasADi's `NlpBuilder`): the same values and derivatives wherever both
//! branches are finite.

use crate::record::Recorded;
use crate::trace::{Arg, Fn1, Fn2, Node};
use std::collections::BTreeMap;
use std::fmt::Write;

mod plan;
use plan::{plan, Plan};

/// How branches are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Branches {
    /// AMPL's if-then-else (`o35`): what the AMPL solver drivers read.
    #[default]
    IfThenElse,
    /// Products with comparisons, for readers without `o35` (CasADi).
    Products,
}

/// Options of the writer.
#[derive(Clone, Debug, Default)]
pub struct NlOptions {
    /// How branches are written.
    pub branches: Branches,
    /// Problem name in the header comment.
    pub name: String,
}

/// The three files and what they hold.
#[derive(Clone, Debug)]
pub struct NlFiles {
    /// The `.nl` file.
    pub nl: String,
    /// The `.row` file: row names in file order, then the objective's.
    pub row: String,
    /// The `.col` file: variable names in file order.
    pub col: String,
    /// The problem's index of each file variable.
    pub var_order: Vec<usize>,
    /// The problem's row of each file row.
    pub row_order: Vec<usize>,
    /// The constant of each file row that went into its bounds (AMPL's
    /// convention for an affine row): the file's row is the problem's
    /// minus this, and so are its bounds.
    pub row_constant: Vec<f64>,
    /// Counts.
    pub stats: NlStats,
}

/// Counts of a written file.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NlStats {
    /// Variables.
    pub vars: usize,
    /// Constraint rows.
    pub rows: usize,
    /// Nonlinear rows.
    pub nonlinear_rows: usize,
    /// Defined variables (common expressions).
    pub defined: usize,
    /// Branches written.
    pub branches: usize,
    /// Jacobian nonzeros.
    pub jacobian_nonzeros: usize,
    /// Objective gradient nonzeros.
    pub gradient_nonzeros: usize,
}

fn opcode1(f: Fn1) -> u32 {
    match f {
        Fn1::Neg => 16,
        Fn1::Abs => 15,
        Fn1::Sqrt => 39,
        Fn1::Exp => 44,
        Fn1::Log => 43,
        Fn1::Log10 => 42,
        Fn1::Sin => 41,
        Fn1::Cos => 46,
        Fn1::Tan => 38,
        Fn1::Asin => 51,
        Fn1::Acos => 53,
        Fn1::Atan => 49,
        Fn1::Sinh => 40,
        Fn1::Cosh => 45,
        Fn1::Tanh => 37,
        Fn1::Asinh => 50,
        Fn1::Acosh => 52,
        Fn1::Atanh => 47,
    }
}

fn opcode2(f: Fn2) -> u32 {
    match f {
        Fn2::Add => 0,
        Fn2::Sub => 1,
        Fn2::Mul => 2,
        Fn2::Div => 3,
        Fn2::Pow => 5,
        Fn2::Atan2 => 48,
    }
}

/// A number as the file writes it (shortest round-trip form).
fn num(c: f64) -> String {
    format!("{c:?}")
}

struct Emitter<'a> {
    nodes: &'a [Node],
    plan: &'a Plan,
    n: usize,
    branches: Branches,
    out: String,
    written_branches: usize,
}

impl Emitter<'_> {
    /// An argument as a reference (variable, defined variable, number) or
    /// its expression tree.
    fn arg(&mut self, a: Arg) {
        match a {
            Arg::Const(c) => {
                let _ = writeln!(self.out, "n{}", num(c));
            }
            Arg::Node(i) => match (&self.nodes[i as usize], self.plan.defined[i as usize]) {
                (Node::Var(v), _) => {
                    let _ = writeln!(self.out, "v{}", self.plan.var_pos[*v as usize]);
                }
                (_, Some(k)) => {
                    let _ = writeln!(self.out, "v{}", self.n + k as usize);
                }
                (node, None) => self.node(*node),
            },
        }
    }

    /// The expression of a node (never a reference to itself).
    fn node(&mut self, node: Node) {
        match node {
            Node::Var(v) => {
                let _ = writeln!(self.out, "v{}", self.plan.var_pos[v as usize]);
            }
            Node::F1(f, a) => {
                let _ = writeln!(self.out, "o{}", opcode1(f));
                self.arg(a);
            }
            Node::F2(f, a, b) => {
                let _ = writeln!(self.out, "o{}", opcode2(f));
                self.arg(a);
                self.arg(b);
            }
            Node::IfLess(a, b, t, e) => {
                self.written_branches += 1;
                match self.branches {
                    Branches::IfThenElse => {
                        self.out.push_str("o35\no22\n");
                        self.arg(a);
                        self.arg(b);
                        self.arg(t);
                        self.arg(e);
                    }
                    Branches::Products => {
                        self.out.push_str("o0\no2\no22\n");
                        self.arg(a);
                        self.arg(b);
                        self.arg(t);
                        self.out.push_str("o2\no28\n");
                        self.arg(a);
                        self.arg(b);
                        self.arg(e);
                    }
                }
            }
        }
    }

    fn defined(&mut self, list: &[u32], k: usize) {
        for &i in list {
            let d = self.plan.defined[i as usize].unwrap_or(0) as usize;
            let _ = writeln!(self.out, "V{} 0 {k}", self.n + d);
            self.node(self.nodes[i as usize]);
        }
    }
}

/// Bounds in the file's coding (`r` and `b` segments).
fn bounds(lo: f64, hi: f64) -> String {
    match (lo.is_finite(), hi.is_finite()) {
        _ if lo == hi => format!("4 {}", num(lo)),
        (true, true) => format!("0 {} {}", num(lo), num(hi)),
        (false, true) => format!("1 {}", num(hi)),
        (true, false) => format!("2 {}", num(lo)),
        (false, false) => "3".into(),
    }
}

/// The Jacobian rows in file order, `(file variable, coefficient)`, and
/// the objective gradient's: affine coefficients, zeros for the
/// sparsity of nonlinear expressions.
#[allow(clippy::type_complexity)]
fn linear_parts(plan: &Plan) -> (Vec<Vec<(usize, f64)>>, BTreeMap<usize, f64>) {
    let mut jac = Vec::with_capacity(plan.row_order.len());
    for (fr, &r) in plan.row_order.iter().enumerate() {
        let mut e: Vec<(usize, f64)> = match &plan.row_affine[r] {
            Some(f) => f
                .coef
                .iter()
                .filter(|(_, c)| **c != 0.0)
                .map(|(v, c)| (plan.var_pos[*v as usize], *c))
                .collect(),
            None => plan.row_vars[fr]
                .iter()
                .map(|&v| (plan.var_pos[v as usize], 0.0))
                .collect(),
        };
        e.sort_by_key(|p| p.0);
        jac.push(e);
    }
    let mut grad: BTreeMap<usize, f64> = plan
        .obj_vars
        .iter()
        .map(|&v| (plan.var_pos[v as usize], 0.0))
        .collect();
    for (v, c) in &plan.obj_affine.coef {
        if *c != 0.0 {
            *grad.entry(plan.var_pos[*v as usize]).or_insert(0.0) += c;
        }
    }
    (jac, grad)
}

/// The ten header lines.
fn header(rec: &Recorded, plan: &Plan, name: &str, nz: [usize; 2], names: [usize; 2]) -> String {
    let (n, m) = (rec.num_vars(), rec.rows.len());
    let nlc = plan.row_vars.len();
    let nlo = usize::from(!plan.obj_nonlinear.is_empty());
    let eqns = rec.row_specs.iter().filter(|r| r.lo == r.hi).count();
    let ranges = rec
        .row_specs
        .iter()
        .filter(|r| r.lo != r.hi && r.lo.is_finite() && r.hi.is_finite())
        .count();
    let c = plan.counts;
    format!(
        "g3 1 1 0\t# problem {name}\n {n} {m} 1 {ranges} {eqns} 0\t# vars, constraints, objectives, ranges, eqns, lcons\n \
         {nlc} {nlo} 0 0 0 0\t# nonlinear constrs, objs; ccons: lin, nonlin, nd, nzlb\n \
         0 0\t# network constraints: nonlinear, linear\n \
         {} {} {}\t# nonlinear vars in constraints, objectives, both\n \
         0 0 0 1\t# linear network variables; functions; arith, flags\n \
         0 0 0 0 0\t# discrete variables: binary, integer, nonlinear (b,c,o)\n \
         {} {}\t# nonzeros in Jacobian, obj. gradient\n \
         {} {}\t# max name lengths: constraints, variables\n \
         {} {} {} {} {}\t# common exprs: b,c,o,c1,o1\n",
        plan.nlvc, plan.nlvo, plan.nlvb, nz[0], nz[1], names[0], names[1], c[0], c[1], c[2], c[3], c[4],
    )
}

/// The `V`, `C` and `O` segments; returns the branches written.
fn expressions(em: &mut Emitter<'_>, rec: &Recorded) -> usize {
    let plan = em.plan;
    em.defined(&plan.first, 0);
    for (fr, &r) in plan.row_order.iter().enumerate() {
        em.defined(&plan.per_row[fr], fr + 1);
        let _ = writeln!(em.out, "C{fr}");
        match plan.row_affine[r] {
            Some(_) => em.out.push_str("n0\n"),
            None => em.arg(rec.rows[r]),
        }
    }
    em.defined(&plan.in_obj, rec.rows.len() + 1);
    em.out.push_str("O0 0\n");
    let konst = plan.obj_affine.constant;
    let mut terms: Vec<Arg> = plan.obj_nonlinear.clone();
    if konst != 0.0 || terms.is_empty() {
        terms.push(Arg::Const(konst));
    }
    if terms.len() > 1 {
        let _ = writeln!(em.out, "o54\n{}", terms.len());
    }
    for t in terms {
        em.arg(t);
    }
    em.written_branches
}

/// The `x`, `r`, `b`, `k`, `J` and `G` segments.
fn numeric_segments(
    out: &mut String,
    rec: &Recorded,
    plan: &Plan,
    jac: &[Vec<(usize, f64)>],
    grad: &BTreeMap<usize, f64>,
) {
    let n = rec.num_vars();
    let _ = writeln!(out, "x{n}");
    for (p, &v) in plan.var_order.iter().enumerate() {
        let _ = writeln!(out, "{p} {}", num(rec.vars[v].start));
    }
    if !rec.rows.is_empty() {
        out.push_str("r\n");
        for &r in &plan.row_order {
            let k = plan.row_affine[r].as_ref().map_or(0.0, |f| f.constant);
            let s = &rec.row_specs[r];
            let _ = writeln!(out, "{}", bounds(s.lo - k, s.hi - k));
        }
    }
    out.push_str("b\n");
    for &v in &plan.var_order {
        let s = &rec.vars[v];
        let _ = writeln!(out, "{}", bounds(s.lo, s.hi));
    }
    let mut col_count = vec![0usize; n];
    for e in jac.iter().flatten() {
        col_count[e.0] += 1;
    }
    let _ = writeln!(out, "k{}", n.saturating_sub(1));
    let mut cum = 0;
    for c in col_count.iter().take(n.saturating_sub(1)) {
        cum += c;
        let _ = writeln!(out, "{cum}");
    }
    for (fr, e) in jac.iter().enumerate() {
        if e.is_empty() {
            continue;
        }
        let _ = writeln!(out, "J{fr} {}", e.len());
        for (v, c) in e {
            let _ = writeln!(out, "{v} {}", num(*c));
        }
    }
    if !grad.is_empty() {
        let _ = writeln!(out, "G0 {}", grad.len());
        for (v, c) in grad {
            let _ = writeln!(out, "{v} {}", num(*c));
        }
    }
}

/// Write `rec` as an `.nl` file with its `.row` and `.col` files.
pub fn write_nl(rec: &Recorded, opts: &NlOptions) -> NlFiles {
    let plan = plan(rec, opts.branches);
    let (jac, grad) = linear_parts(&plan);
    let nzc: usize = jac.iter().map(Vec::len).sum();
    let row_names: Vec<&str> = plan
        .row_order
        .iter()
        .map(|&r| rec.row_specs[r].name.as_str())
        .chain(std::iter::once("objective"))
        .collect();
    let col_names: Vec<&str> = plan
        .var_order
        .iter()
        .map(|&v| rec.vars[v].name.as_str())
        .collect();
    let longest = |v: &[&str]| v.iter().map(|s| s.len()).max().unwrap_or(0);
    let name = if opts.name.is_empty() {
        "ctp"
    } else {
        &opts.name
    };
    let out = header(
        rec,
        &plan,
        name,
        [nzc, grad.len()],
        [longest(&row_names), longest(&col_names)],
    );
    let mut em = Emitter {
        nodes: &rec.nodes,
        plan: &plan,
        n: rec.num_vars(),
        branches: opts.branches,
        out,
        written_branches: 0,
    };
    let branches = expressions(&mut em, rec);
    let mut out = em.out;
    numeric_segments(&mut out, rec, &plan, &jac, &grad);
    let lines = |v: &[&str]| v.iter().map(|s| format!("{s}\n")).collect::<String>();
    NlFiles {
        nl: out,
        row: lines(&row_names),
        col: lines(&col_names),
        var_order: plan.var_order.clone(),
        row_order: plan.row_order.clone(),
        row_constant: plan
            .row_order
            .iter()
            .map(|&r| plan.row_affine[r].as_ref().map_or(0.0, |f| f.constant))
            .collect(),
        stats: NlStats {
            vars: rec.num_vars(),
            rows: rec.rows.len(),
            nonlinear_rows: plan.row_vars.len(),
            defined: plan.counts.iter().sum(),
            branches,
            jacobian_nonzeros: nzc,
            gradient_nonzeros: grad.len(),
        },
    }
}
