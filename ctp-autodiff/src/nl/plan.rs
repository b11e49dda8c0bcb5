//! What the `.nl` writer decides before it writes ([`plan`]): the affine
//! rows and objective terms, the nodes used more than once (defined
//! variables, classed by their users as AMPL's common expressions), the
//! variable order by nonlinearity and the sparsity of each nonlinear row
//! (the layout of the module docs of [`super`]).

use super::Branches;
use crate::record::Recorded;
use crate::trace::{Arg, Fn1, Fn2, Node};
use std::collections::BTreeMap;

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
pub(super) struct Affine {
    pub(super) coef: BTreeMap<u32, f64>,
    pub(super) constant: f64,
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
pub(super) struct Plan {
    /// File index of each variable (by global index).
    pub(super) var_pos: Vec<usize>,
    /// Global index of the variable at each file position.
    pub(super) var_order: Vec<usize>,
    /// Problem row of each file row.
    pub(super) row_order: Vec<usize>,
    /// Affine form of each row that is affine (by problem row).
    pub(super) row_affine: Vec<Option<Affine>>,
    /// Nonlinear objective terms and the affine part of the objective.
    pub(super) obj_nonlinear: Vec<Arg>,
    pub(super) obj_affine: Affine,
    /// Defined variable number of each node that is one.
    pub(super) defined: Vec<Option<u32>>,
    /// Defined nodes by group: both/many rows (written first), per file
    /// row, objective.
    pub(super) first: Vec<u32>,
    pub(super) per_row: Vec<Vec<u32>>,
    pub(super) in_obj: Vec<u32>,
    pub(super) counts: [usize; 5],
    /// Sparsity of each nonlinear row (global variable indices, sorted).
    pub(super) row_vars: Vec<Vec<u32>>,
    pub(super) obj_vars: Vec<u32>,
    pub(super) nlvc: usize,
    pub(super) nlvo: usize,
    pub(super) nlvb: usize,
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

pub(super) fn plan(rec: &Recorded, branches: Branches) -> Plan {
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
