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

/// Who uses a node (transitively): AMPL's classes of common expressions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Users {
    None,
    /// Both constraints and the objective.
    Both,
    /// Several constraints.
    ManyCon,
    /// One constraint (file index).
    Con(u32),
    /// The objective only.
    Obj,
}

impl Users {
    fn merge(self, o: Users) -> Users {
        use Users::*;
        match (self, o) {
            (None, x) | (x, None) => x,
            (Both, _) | (_, Both) => Both,
            (Obj, Obj) => Obj,
            (Obj, _) | (_, Obj) => Both,
            (Con(a), Con(b)) if a == b => Con(a),
            _ => ManyCon,
        }
    }
}

fn args(n: &Node) -> impl Iterator<Item = Arg> {
    let v: [Option<Arg>; 4] = match *n {
        Node::Var(_) => [None; 4],
        Node::F1(_, a) => [Some(a), None, None, None],
        Node::F2(_, a, b) => [Some(a), Some(b), None, None],
        Node::IfLess(a, b, t, e) => [Some(a), Some(b), Some(t), Some(e)],
    };
    v.into_iter().flatten()
}

fn node_args(n: &Node) -> impl Iterator<Item = u32> {
    args(n).filter_map(|a| match a {
        Arg::Node(i) => Some(i),
        Arg::Const(_) => None,
    })
}

/// An affine form: coefficients by variable (global index) and a constant.
#[derive(Clone, Debug, Default)]
struct Affine {
    coef: BTreeMap<u32, f64>,
    constant: f64,
}

/// The affine form of every node that is affine in the variables (`None`
/// for the others), in node order. Forms are built only along affine
/// chains, which are short (bounds, linear maps).
fn affine_forms(nodes: &[Node], needed: &[bool]) -> Vec<Option<Affine>> {
    let mut forms: Vec<Option<Affine>> = Vec::with_capacity(nodes.len());
    for (i, n) in nodes.iter().enumerate() {
        if !needed[i] {
            forms.push(None);
            continue;
        }
        let get = |a: &Arg| -> Option<Affine> {
            match *a {
                Arg::Const(c) => Some(Affine {
                    coef: BTreeMap::new(),
                    constant: c,
                }),
                Arg::Node(j) => forms[j as usize].clone(),
            }
        };
        let scale = |mut f: Affine, s: f64| {
            f.coef.values_mut().for_each(|c| *c *= s);
            f.constant *= s;
            f
        };
        let cst = |a: &Arg| match *a {
            Arg::Const(c) => Some(c),
            Arg::Node(_) => None,
        };
        let form = match n {
            Node::Var(v) => Some(Affine {
                coef: BTreeMap::from([(*v, 1.0)]),
                constant: 0.0,
            }),
            Node::F1(Fn1::Neg, a) => get(a).map(|f| scale(f, -1.0)),
            Node::F2(op @ (Fn2::Add | Fn2::Sub), a, b) => match (get(a), get(b)) {
                (Some(mut fa), Some(fb)) => {
                    let s = if *op == Fn2::Add { 1.0 } else { -1.0 };
                    for (v, c) in fb.coef {
                        *fa.coef.entry(v).or_insert(0.0) += s * c;
                    }
                    fa.constant += s * fb.constant;
                    Some(fa)
                }
                _ => None,
            },
            Node::F2(Fn2::Mul, a, b) => match (cst(a), cst(b)) {
                (Some(c), _) => get(b).map(|f| scale(f, c)),
                (_, Some(c)) => get(a).map(|f| scale(f, c)),
                _ => None,
            },
            Node::F2(Fn2::Div, a, b) => cst(b).and_then(|c| get(a).map(|f| scale(f, 1.0 / c))),
            _ => None,
        };
        forms.push(form);
    }
    forms
}

/// What the writer decided about the graph.
struct Plan {
    /// File index of each variable (by global index).
    var_pos: Vec<usize>,
    /// Global index of the variable at each file position.
    var_order: Vec<usize>,
    /// Problem row of each file row.
    row_order: Vec<usize>,
    /// Affine form of each row that is affine (by problem row).
    row_affine: Vec<Option<Affine>>,
    /// Nonlinear objective terms and the affine part of the objective.
    obj_nonlinear: Vec<Arg>,
    obj_affine: Affine,
    /// Defined variable number of each node that is one.
    defined: Vec<Option<u32>>,
    /// Defined nodes by group: both/many rows (written first), per file
    /// row, objective.
    first: Vec<u32>,
    per_row: Vec<Vec<u32>>,
    in_obj: Vec<u32>,
    counts: [usize; 5],
    /// Sparsity of each nonlinear row (global variable indices, sorted).
    row_vars: Vec<Vec<u32>>,
    obj_vars: Vec<u32>,
    nlvc: usize,
    nlvo: usize,
    nlvb: usize,
}

/// The variables a subgraph reads, with a visit stamp per node.
fn vars_of(nodes: &[Node], root: Arg, stamp: &mut [u32], tag: u32, out: &mut Vec<u32>) {
    out.clear();
    let Arg::Node(r) = root else { return };
    let mut stack = vec![r];
    while let Some(i) = stack.pop() {
        if stamp[i as usize] == tag {
            continue;
        }
        stamp[i as usize] = tag;
        match &nodes[i as usize] {
            Node::Var(v) => out.push(*v),
            n => stack.extend(node_args(n)),
        }
    }
    out.sort_unstable();
}

/// The affine form of an argument, if it is affine.
fn form_of(a: &Arg, affine: &[Option<Affine>]) -> Option<Affine> {
    match a {
        Arg::Const(c) => Some(Affine {
            coef: BTreeMap::new(),
            constant: *c,
        }),
        Arg::Node(i) => affine[*i as usize].clone(),
    }
}

/// The objective's nonlinear terms and the sum of its affine ones.
fn split_objective(rec: &Recorded, affine: &[Option<Affine>]) -> (Vec<Arg>, Affine) {
    let mut sum = Affine::default();
    let mut nonlinear = Vec::new();
    for (_, a) in &rec.objective {
        match form_of(a, affine) {
            Some(f) => {
                for (v, c) in f.coef {
                    *sum.coef.entry(v).or_insert(0.0) += c;
                }
                sum.constant += f.constant;
            }
            None => nonlinear.push(*a),
        }
    }
    (nonlinear, sum)
}

/// Which nodes the nonlinear expressions reach, how often each is used
/// (a branch's comparison arguments twice when written as products), and
/// by whom (transitively).
fn uses_and_users(
    nodes: &[Node],
    rows: &[Arg],
    obj: &[Arg],
    branches: Branches,
) -> (Vec<bool>, Vec<u32>, Vec<Users>) {
    let mut uses = vec![0u32; nodes.len()];
    let mut users = vec![Users::None; nodes.len()];
    let mut reached = vec![false; nodes.len()];
    let roots = rows
        .iter()
        .enumerate()
        .map(|(fr, a)| (a, Users::Con(fr as u32)))
        .chain(obj.iter().map(|a| (a, Users::Obj)));
    for (a, who) in roots {
        if let Arg::Node(i) = a {
            let i = *i as usize;
            reached[i] = true;
            uses[i] += 1;
            users[i] = users[i].merge(who);
        }
    }
    for i in (0..nodes.len()).rev() {
        if !reached[i] {
            continue;
        }
        let u = users[i];
        for j in node_args(&nodes[i]) {
            let j = j as usize;
            reached[j] = true;
            uses[j] += 1;
            users[j] = users[j].merge(u);
        }
        if let (Node::IfLess(a, b, _, _), Branches::Products) = (&nodes[i], branches) {
            for x in [a, b] {
                if let Arg::Node(j) = x {
                    uses[*j as usize] += 1;
                }
            }
        }
    }
    (reached, uses, users)
}

/// The defined variables: reached nodes used more than once (not
/// variables), grouped and numbered as AMPL orders common expressions.
struct Defined {
    number: Vec<Option<u32>>,
    first: Vec<u32>,
    per_row: Vec<Vec<u32>>,
    in_obj: Vec<u32>,
    counts: [usize; 5],
}

fn defined_variables(
    nodes: &[Node],
    (reached, uses, users): &(Vec<bool>, Vec<u32>, Vec<Users>),
    rows: usize,
) -> Defined {
    let mut per_row = vec![Vec::new(); rows];
    let (mut both, mut many, mut in_obj) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..nodes.len() {
        if !reached[i] || uses[i] < 2 || matches!(nodes[i], Node::Var(_)) {
            continue;
        }
        match users[i] {
            Users::Both => both.push(i as u32),
            Users::ManyCon => many.push(i as u32),
            Users::Con(r) => per_row[r as usize].push(i as u32),
            Users::Obj => in_obj.push(i as u32),
            Users::None => {}
        }
    }
    let counts = [
        both.len(),
        many.len(),
        0,
        per_row.iter().map(Vec::len).sum(),
        in_obj.len(),
    ];
    let mut first = both;
    first.extend(many);
    let mut number = vec![None; nodes.len()];
    let all = first.iter().chain(per_row.iter().flatten()).chain(&in_obj);
    for (k, &i) in all.enumerate() {
        number[i as usize] = Some(k as u32);
    }
    Defined {
        number,
        first,
        per_row,
        in_obj,
        counts,
    }
}

/// The variable order (nonlinear in both, in constraints only, in the
/// objective only, linear) and AMPL's counts `nlvc`, `nlvo`, `nlvb`.
fn variable_order(n: usize, row_vars: &[Vec<u32>], obj_vars: &[u32]) -> (Vec<usize>, [usize; 3]) {
    let (mut in_con, mut in_o) = (vec![false; n], vec![false; n]);
    for &v in row_vars.iter().flatten() {
        in_con[v as usize] = true;
    }
    for &v in obj_vars {
        in_o[v as usize] = true;
    }
    let class = |v: usize| match (in_con[v], in_o[v]) {
        (true, true) => 0,
        (true, false) => 1,
        (false, true) => 2,
        (false, false) => 3,
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&v| (class(v), v));
    let nlvb = (0..n).filter(|&v| class(v) == 0).count();
    let nlvc = nlvb + (0..n).filter(|&v| class(v) == 1).count();
    let obj_only = (0..n).filter(|&v| class(v) == 2).count();
    // AMPL's convention: the first nlvo variables are nonlinear in the
    // objective, so with objective-only ones it counts all nonlinear ones
    let nlvo = if obj_only > 0 { nlvc + obj_only } else { nlvb };
    (order, [nlvc, nlvo, nlvb])
}

fn plan(rec: &Recorded, branches: Branches) -> Plan {
    let nodes = &rec.nodes;
    let mut roots = vec![false; nodes.len()];
    for a in rec.rows.iter().chain(rec.objective.iter().map(|(_, a)| a)) {
        if let Arg::Node(i) = a {
            roots[*i as usize] = true;
        }
    }
    let affine = affine_forms(nodes, &reached_closure(nodes, &roots));
    let row_affine: Vec<Option<Affine>> = rec.rows.iter().map(|a| form_of(a, &affine)).collect();
    let (obj_nonlinear, obj_affine) = split_objective(rec, &affine);
    // nonlinear rows first, in problem order
    let nonlinear: Vec<usize> = (0..rec.rows.len())
        .filter(|&r| row_affine[r].is_none())
        .collect();
    let row_order: Vec<usize> = nonlinear
        .iter()
        .copied()
        .chain((0..rec.rows.len()).filter(|&r| row_affine[r].is_some()))
        .collect();
    let nl_rows: Vec<Arg> = nonlinear.iter().map(|&r| rec.rows[r]).collect();
    let usage = uses_and_users(nodes, &nl_rows, &obj_nonlinear, branches);
    let defined = defined_variables(nodes, &usage, rec.rows.len());
    // sparsity of the nonlinear expressions
    let mut stamp = vec![u32::MAX; nodes.len()];
    let mut buf = Vec::new();
    let mut row_vars = Vec::with_capacity(nl_rows.len());
    for (fr, &a) in nl_rows.iter().enumerate() {
        vars_of(nodes, a, &mut stamp, fr as u32, &mut buf);
        row_vars.push(buf.clone());
    }
    let mut obj_vars: Vec<u32> = Vec::new();
    for a in &obj_nonlinear {
        vars_of(nodes, *a, &mut stamp, nl_rows.len() as u32, &mut buf);
        obj_vars.extend(&buf);
    }
    obj_vars.sort_unstable();
    obj_vars.dedup();
    let (var_order, [nlvc, nlvo, nlvb]) = variable_order(rec.num_vars(), &row_vars, &obj_vars);
    let mut var_pos = vec![0; rec.num_vars()];
    for (p, &v) in var_order.iter().enumerate() {
        var_pos[v] = p;
    }
    Plan {
        var_pos,
        var_order,
        row_order,
        row_affine,
        obj_nonlinear,
        obj_affine,
        defined: defined.number,
        first: defined.first,
        per_row: defined.per_row,
        in_obj: defined.in_obj,
        counts: defined.counts,
        row_vars,
        obj_vars,
        nlvc,
        nlvo,
        nlvb,
    }
}

/// The nodes reached from the marked ones.
fn reached_closure(nodes: &[Node], marked: &[bool]) -> Vec<bool> {
    let mut r = marked.to_vec();
    for i in (0..nodes.len()).rev() {
        if r[i] {
            for j in node_args(&nodes[i]) {
                r[j as usize] = true;
            }
        }
    }
    r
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
