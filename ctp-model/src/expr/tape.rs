//! Symbols, functions and the compiled form of an expression: a tape of
//! operations in postfix order, evaluated with an explicit value stack.
//!
//! Compiling walks the tree with an explicit work stack and folds each
//! chain ([`AstNode::Sum`], [`AstNode::Prod`]) left to right, so a term
//! of any size compiles and evaluates without recursion. The tape performs
//! the operations of the recursive evaluation it replaces, in the same
//! order (`a + b + c` is `(a + b) + c`; `x * 0.02` multiplies by an `f64`;
//! an integer power is `powi`), so values and derivatives are the same
//! bits. The value stack holds as many values as the tape's deepest point
//! needs (two for a flat sum of products), on the machine stack up to
//! [`INLINE_STACK`] values, else on the heap.

use super::parse::{Ast, AstNode, BinOp};
use super::{ExprError, ExprErrorKind};
use crate::declare::VehicleAt;
#[cfg(doc)]
use crate::declare::{Duration, Full, InputSet, Motion, Position, PositionTime, Velocity};
use crate::geometry::smooth_atan2;
use ctp_autodiff::trace::select_less;
use ctp_autodiff::Scalar;
use std::collections::BTreeMap;

// ---------------------------------------------------------------------------
// Symbols

/// A field of [`VehicleAt`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Field {
    /// `t`
    Time,
    /// `T`
    Duration,
    /// `x`
    X,
    /// `y`
    Y,
    /// `h`
    H,
    /// `vx`
    Vx,
    /// `vy`
    Vy,
    /// `vh`
    Vh,
    /// `v`
    V,
    /// `gamma`
    Gamma,
    /// `psi`
    Psi,
    /// `mu`
    Mu,
    /// `n_x`
    Nx,
    /// `n_h`
    Nh,
    /// `ax`
    Ax,
    /// `ay`
    Ay,
    /// `ah`
    Ah,
    /// `A`
    BankA,
    /// `B`
    BankB,
}

impl Field {
    /// The field's value.
    #[inline]
    pub fn get<S: Scalar>(self, s: &VehicleAt<S>) -> S {
        match self {
            Field::Time => s.t,
            Field::Duration => s.duration,
            Field::X => s.pos[0],
            Field::Y => s.pos[1],
            Field::H => s.pos[2],
            Field::Vx => s.vel[0],
            Field::Vy => s.vel[1],
            Field::Vh => s.vel[2],
            Field::V => s.v,
            Field::Gamma => s.gamma,
            Field::Psi => s.psi,
            Field::Mu => s.mu(),
            Field::Nx => s.n_x,
            Field::Nh => s.n_h(),
            Field::Ax => s.acc[0],
            Field::Ay => s.acc[1],
            Field::Ah => s.acc[2],
            Field::BankA => s.a,
            Field::BankB => s.b,
        }
    }
}

/// Which aircraft a symbol reads: the term's own, or `a` / `b` of a pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Who {
    /// The aircraft of a vehicle term.
    Own,
    /// The first aircraft of a pair (vehicle `j`).
    A,
    /// The second aircraft of a pair (vehicle `k > j`).
    B,
}

/// The symbols of a vehicle term, with their SI units.
pub const VEHICLE_SYMBOLS: [(&str, Field, &str); 19] = [
    ("t", Field::Time, "s"),
    ("T", Field::Duration, "s"),
    ("x", Field::X, "m"),
    ("y", Field::Y, "m"),
    ("h", Field::H, "m"),
    ("vx", Field::Vx, "m/s"),
    ("vy", Field::Vy, "m/s"),
    ("vh", Field::Vh, "m/s"),
    ("v", Field::V, "m/s"),
    ("gamma", Field::Gamma, "rad"),
    ("psi", Field::Psi, "rad"),
    ("mu", Field::Mu, "rad"),
    ("n_x", Field::Nx, "g"),
    ("n_h", Field::Nh, "g"),
    ("ax", Field::Ax, "m/s^2"),
    ("ay", Field::Ay, "m/s^2"),
    ("ah", Field::Ah, "m/s^2"),
    ("A", Field::BankA, "g"),
    ("B", Field::BankB, "g"),
];

/// The symbols of a pairwise term (positions and times only).
pub const PAIR_SYMBOLS: [(&str, Who, Field); 11] = [
    ("t", Who::A, Field::Time),
    ("a.t", Who::A, Field::Time),
    ("a.T", Who::A, Field::Duration),
    ("a.x", Who::A, Field::X),
    ("a.y", Who::A, Field::Y),
    ("a.h", Who::A, Field::H),
    ("b.t", Who::B, Field::Time),
    ("b.T", Who::B, Field::Duration),
    ("b.x", Who::B, Field::X),
    ("b.y", Who::B, Field::Y),
    ("b.h", Who::B, Field::H),
];

/// Functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum F1 {
    Sqrt,
    Exp,
    Log,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Abs,
}

/// Functions of two arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum F2 {
    Atan2,
    Min,
    Max,
}

const FUNCTIONS1: [(&str, F1); 13] = [
    ("sqrt", F1::Sqrt),
    ("exp", F1::Exp),
    ("log", F1::Log),
    ("sin", F1::Sin),
    ("cos", F1::Cos),
    ("tan", F1::Tan),
    ("asin", F1::Asin),
    ("acos", F1::Acos),
    ("atan", F1::Atan),
    ("sinh", F1::Sinh),
    ("cosh", F1::Cosh),
    ("tanh", F1::Tanh),
    ("abs", F1::Abs),
];
const FUNCTIONS2: [(&str, F2); 3] = [("atan2", F2::Atan2), ("min", F2::Min), ("max", F2::Max)];

/// Names of every function of the language.
pub fn function_names() -> Vec<&'static str> {
    FUNCTIONS1
        .iter()
        .map(|(n, _)| *n)
        .chain(FUNCTIONS2.iter().map(|(n, _)| *n))
        .collect()
}

/// Constants every expression knows besides its own: `pi` and `g`.
pub const BUILTIN_CONSTANTS: [&str; 2] = ["pi", "g"];

// ---------------------------------------------------------------------------
// Compiled expressions

fn f1<S: Scalar>(f: F1, x: S) -> S {
    match f {
        F1::Sqrt => x.sqrt(),
        F1::Exp => x.exp(),
        F1::Log => x.ln(),
        F1::Sin => x.sin(),
        F1::Cos => x.cos(),
        F1::Tan => x.tan(),
        F1::Asin => x.asin(),
        F1::Acos => x.acos(),
        F1::Atan => x.atan(),
        F1::Sinh => x.sinh(),
        F1::Cosh => x.cosh(),
        F1::Tanh => x.tanh(),
        F1::Abs => select_less(x, S::from(0.0), || -x, || x),
    }
}

fn f2<S: Scalar>(f: F2, x: S, y: S) -> S {
    match f {
        F2::Atan2 => smooth_atan2(x, y),
        F2::Min => select_less(y, x, || y, || x),
        F2::Max => select_less(x, y, || y, || x),
    }
}

/// Where an expression reads its symbols.
trait Env<S> {
    fn get(&self, who: Who, f: Field) -> S;
}

impl<S: Scalar> Env<S> for VehicleAt<S> {
    #[inline]
    fn get(&self, _who: Who, f: Field) -> S {
        f.get(self)
    }
}

struct PairEnv<'a, S>(&'a VehicleAt<S>, &'a VehicleAt<S>);

impl<S: Scalar> Env<S> for PairEnv<'_, S> {
    #[inline]
    fn get(&self, who: Who, f: Field) -> S {
        match who {
            Who::B => f.get(self.1),
            _ => f.get(self.0),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Context<'a> {
    /// A pairwise term (symbols `a.x`, `b.h`, ...) rather than a vehicle
    /// term (`x`, `v`, ...).
    pub pair: bool,
    /// Named constants (besides `pi` and `g`).
    pub constants: &'a BTreeMap<String, f64>,
    /// Gravity, m/s^2 (the constant `g`).
    pub g: f64,
}

impl Context<'_> {
    fn symbol_names(&self) -> Vec<String> {
        let state: Vec<&str> = if self.pair {
            PAIR_SYMBOLS.iter().map(|s| s.0).collect()
        } else {
            VEHICLE_SYMBOLS.iter().map(|s| s.0).collect()
        };
        state
            .into_iter()
            .chain(BUILTIN_CONSTANTS)
            .map(String::from)
            .chain(self.constants.keys().cloned())
            .collect()
    }
    fn constant(&self, name: &str) -> Option<f64> {
        match name {
            "pi" => Some(std::f64::consts::PI),
            "g" => Some(self.g),
            _ => self.constants.get(name).copied(),
        }
    }
    fn state(&self, name: &str) -> Option<(Who, Field)> {
        if self.pair {
            PAIR_SYMBOLS
                .iter()
                .find(|s| s.0 == name)
                .map(|s| (s.1, s.2))
        } else {
            VEHICLE_SYMBOLS
                .iter()
                .find(|s| s.0 == name)
                .map(|s| (Who::Own, s.1))
        }
    }
}

/// One operation of a tape. `Const` and `Var` push a value; the binary
/// operations (`Add` .. `Pow`, `F2`) pop `b` and replace the top `a` by
/// `a op b`; the others replace the top.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    Const(f64),
    Var(Who, Field),
    Neg,
    Add,
    Sub,
    Mul,
    Div,
    /// `a.powd(b)`
    Pow,
    /// `a + c`
    AddC(f64),
    /// `a - c`
    SubC(f64),
    /// `-a + c` (for `c - a`)
    CSub(f64),
    /// `a * c`
    MulC(f64),
    /// `a / c`
    DivC(f64),
    /// `recip(a) * c` (for `c / a`)
    CDiv(f64),
    Powi(i32),
    Powf(f64),
    F1(F1),
    F2(F2),
}

impl Op {
    /// Change of the stack's height.
    fn height(self) -> isize {
        match self {
            Op::Const(_) | Op::Var(..) => 1,
            Op::Add | Op::Sub | Op::Mul | Op::Div | Op::Pow | Op::F2(_) => -1,
            _ => 0,
        }
    }
    fn binary(op: BinOp) -> Op {
        match op {
            BinOp::Add => Op::Add,
            BinOp::Sub => Op::Sub,
            BinOp::Mul => Op::Mul,
            BinOp::Div => Op::Div,
            BinOp::Pow => Op::Pow,
        }
    }
}

/// Values a tape's stack holds on the machine stack; a tape whose deepest
/// point needs more evaluates on a stack allocated for the call (only
/// expressions with more than this many pending operands, such as
/// `a*(b + c*(d + ...))` nested that deep, do).
pub const INLINE_STACK: usize = 8;

/// Evaluate `tape` with the value stack `st` (at least as deep as the tape
/// needs, which [`Expr::new`] computed).
fn run<S: Scalar, E: Env<S>>(tape: &[Op], e: &E, st: &mut [Option<S>]) -> S {
    let get = |st: &[Option<S>], i: usize| st[i].expect("tape: an operand on the stack");
    let mut n = 0;
    macro_rules! un {
        ($a:ident => $v:expr) => {{
            let $a = get(st, n - 1);
            st[n - 1] = Some($v);
        }};
    }
    macro_rules! bin {
        ($a:ident, $b:ident => $v:expr) => {{
            n -= 1;
            let ($a, $b) = (get(st, n - 1), get(st, n));
            st[n - 1] = Some($v);
        }};
    }
    for op in tape {
        match *op {
            Op::Const(c) => {
                st[n] = Some(S::from(c));
                n += 1;
            }
            Op::Var(w, f) => {
                st[n] = Some(e.get(w, f));
                n += 1;
            }
            Op::Neg => un!(a => -a),
            Op::Add => bin!(a, b => a + b),
            Op::Sub => bin!(a, b => a - b),
            Op::Mul => bin!(a, b => a * b),
            Op::Div => bin!(a, b => a / b),
            Op::Pow => bin!(a, b => a.powd(b)),
            Op::AddC(c) => un!(a => a + c),
            Op::SubC(c) => un!(a => a - c),
            Op::CSub(c) => un!(a => -a + c),
            Op::MulC(c) => un!(a => a * c),
            Op::DivC(c) => un!(a => a / c),
            Op::CDiv(c) => un!(a => a.recip() * c),
            Op::Powi(k) => un!(a => a.powi(k)),
            Op::Powf(p) => un!(a => a.powf(p)),
            Op::F1(f) => un!(a => f1(f, a)),
            Op::F2(f) => bin!(a, b => f2(f, a, b)),
        }
    }
    get(st, 0)
}

/// A subtree compiled: a constant (folded, not yet on the tape) or code.
enum Val {
    Const(f64),
    Code(Vec<Op>),
}

impl Val {
    fn code(self) -> Vec<Op> {
        match self {
            Val::Const(c) => vec![Op::Const(c)],
            Val::Code(t) => t,
        }
    }
    fn then(self, op: Op) -> Val {
        let mut t = self.code();
        t.push(op);
        Val::Code(t)
    }
}

/// `l op r`: constants folded, a constant operand specialised.
fn binary(op: BinOp, l: Val, r: Val) -> Val {
    use Val::{Code, Const};
    match (l, r) {
        (Const(a), Const(b)) => Const(match op {
            BinOp::Add => a + b,
            BinOp::Sub => a - b,
            BinOp::Mul => a * b,
            BinOp::Div => a / b,
            BinOp::Pow => pow_f64(a, b),
        }),
        (Code(x), Const(c)) => {
            let o = match op {
                BinOp::Add => Op::AddC(c),
                BinOp::Sub => Op::SubC(c),
                BinOp::Mul => Op::MulC(c),
                BinOp::Div => Op::DivC(c),
                // n_h^2 = A^2 + B^2: smooth at zero g, where n_h is not
                BinOp::Pow if c == 2.0 && matches!(x[..], [Op::Var(_, Field::Nh)]) => {
                    let Op::Var(w, _) = x[0] else { unreachable!() };
                    let (a, b) = (Op::Var(w, Field::BankA), Op::Var(w, Field::BankB));
                    return Code(vec![a, a, Op::Mul, b, b, Op::Mul, Op::Add]);
                }
                BinOp::Pow => match as_powi(c) {
                    Some(k) => Op::Powi(k),
                    None => Op::Powf(c),
                },
            };
            Code(x).then(o)
        }
        (Const(c), Code(x)) => match op {
            BinOp::Add => Code(x).then(Op::AddC(c)),
            BinOp::Sub => Code(x).then(Op::CSub(c)),
            BinOp::Mul => Code(x).then(Op::MulC(c)),
            BinOp::Div => Code(x).then(Op::CDiv(c)),
            BinOp::Pow => {
                let mut t = Vec::with_capacity(x.len() + 2);
                t.push(Op::Const(c));
                t.extend(x);
                Code(t).then(Op::Pow)
            }
        },
        (Code(mut a), Code(b)) => {
            a.extend(b);
            Code(a).then(Op::binary(op))
        }
    }
}

/// What is left to do while compiling.
enum Work<'a> {
    Visit(&'a Ast),
    Neg,
    Bin(BinOp),
    F1(F1),
    F2(F2),
}

/// Compile a tree with an explicit work stack: post-order, each chain
/// folded left to right as its operands arrive.
fn compile(ast: &Ast, cx: &Context<'_>) -> Result<Val, ExprError> {
    let mut work = vec![Work::Visit(ast)];
    let mut vals: Vec<Val> = Vec::new();
    let pop = |vals: &mut Vec<Val>| vals.pop().expect("compile: an operand");
    while let Some(w) = work.pop() {
        match w {
            Work::Visit(a) => match &a.node {
                AstNode::Num(v) => vals.push(Val::Const(*v)),
                AstNode::Sym(name) => vals.push(symbol(a, name, cx)?),
                AstNode::Neg(x) => {
                    work.push(Work::Neg);
                    work.push(Work::Visit(x));
                }
                AstNode::Sum(first, rest) | AstNode::Prod(first, rest) => {
                    for (op, t) in rest.iter().rev() {
                        work.push(Work::Bin(*op));
                        work.push(Work::Visit(t));
                    }
                    work.push(Work::Visit(first));
                }
                AstNode::Bin(op, l, r) => {
                    work.push(Work::Bin(*op));
                    work.push(Work::Visit(r));
                    work.push(Work::Visit(l));
                }
                AstNode::Call(name, args) => {
                    work.push(function(a, name, args.len())?);
                    work.extend(args.iter().rev().map(Work::Visit));
                }
            },
            Work::Neg => {
                let v = match pop(&mut vals) {
                    Val::Const(c) => Val::Const(-c),
                    x => x.then(Op::Neg),
                };
                vals.push(v);
            }
            Work::Bin(op) => {
                let r = pop(&mut vals);
                let l = pop(&mut vals);
                vals.push(binary(op, l, r));
            }
            Work::F1(f) => {
                let v = match pop(&mut vals) {
                    Val::Const(c) => Val::Const(f1(f, c)),
                    x => x.then(Op::F1(f)),
                };
                vals.push(v);
            }
            Work::F2(f) => {
                let b = pop(&mut vals);
                let a = pop(&mut vals);
                let v = match (a, b) {
                    (Val::Const(a), Val::Const(b)) => Val::Const(f2(f, a, b)),
                    (a, b) => {
                        let mut t = a.code();
                        t.extend(b.code());
                        Val::Code(t).then(Op::F2(f))
                    }
                };
                vals.push(v);
            }
        }
    }
    Ok(pop(&mut vals))
}

/// A symbol: a state field or a constant.
fn symbol(a: &Ast, name: &str, cx: &Context<'_>) -> Result<Val, ExprError> {
    if let Some((w, f)) = cx.state(name) {
        Ok(Val::Code(vec![Op::Var(w, f)]))
    } else if let Some(c) = cx.constant(name) {
        Ok(Val::Const(c))
    } else {
        Err(ExprError::at(
            a.span.clone(),
            ExprErrorKind::UnknownSymbol {
                name: name.to_string(),
                known: cx.symbol_names(),
            },
        ))
    }
}

/// The function a call names, checked for its number of arguments.
fn function(a: &Ast, name: &str, got: usize) -> Result<Work<'static>, ExprError> {
    let arity = |expected: usize| {
        if got == expected {
            Ok(())
        } else {
            Err(ExprError::at(
                a.span.clone(),
                ExprErrorKind::Arity {
                    function: name.to_string(),
                    expected,
                    got,
                },
            ))
        }
    };
    if let Some(&(_, f)) = FUNCTIONS1.iter().find(|(n, _)| *n == name) {
        arity(1)?;
        Ok(Work::F1(f))
    } else if let Some(&(_, f)) = FUNCTIONS2.iter().find(|(n, _)| *n == name) {
        arity(2)?;
        Ok(Work::F2(f))
    } else {
        let end = a.span.start + name.len();
        let span = if a.span.end >= end {
            a.span.start..end
        } else {
            a.span.clone()
        };
        Err(ExprError::at(
            span,
            ExprErrorKind::UnknownFunction {
                name: name.to_string(),
                known: function_names().into_iter().map(String::from).collect(),
            },
        ))
    }
}
fn as_powi(c: f64) -> Option<i32> {
    (c.fract() == 0.0 && c.abs() <= 64.0).then_some(c as i32)
}

fn pow_f64(a: f64, b: f64) -> f64 {
    match as_powi(b) {
        Some(n) => a.powi(n),
        None => a.powf(b),
    }
}

/// A compiled expression: evaluate it over any [`Scalar`].
#[derive(Clone, Debug)]
pub struct Expr {
    text: String,
    tape: Vec<Op>,
    /// Deepest point of the tape's value stack.
    depth: usize,
    fields: Vec<(Who, Field)>,
    pair: bool,
}

impl Expr {
    /// Parse and compile `text` in the context `cx`.
    pub fn new(text: &str, cx: &Context<'_>) -> Result<Self, ExprError> {
        let ast = super::parse(text)?;
        let tape = compile(&ast, cx)?.code();
        let (mut h, mut depth) = (0isize, 0isize);
        let mut fields = Vec::new();
        for op in &tape {
            h += op.height();
            depth = depth.max(h);
            if let Op::Var(w, f) = *op {
                if !fields.contains(&(w, f)) {
                    fields.push((w, f));
                }
            }
        }
        debug_assert_eq!(h, 1, "a tape leaves one value");
        Ok(Self {
            text: text.to_string(),
            tape,
            depth: depth as usize,
            fields,
            pair: cx.pair,
        })
    }
    /// The source text.
    pub fn text(&self) -> &str {
        &self.text
    }
    /// The state fields the expression reads.
    pub fn fields(&self) -> &[(Who, Field)] {
        &self.fields
    }
    /// A pairwise expression.
    pub fn is_pair(&self) -> bool {
        self.pair
    }
    /// The value, if the expression folded to a constant.
    pub fn constant(&self) -> Option<f64> {
        match self.tape[..] {
            [Op::Const(c)] => Some(c),
            _ => None,
        }
    }
    /// Operations of the compiled tape.
    pub fn len(&self) -> usize {
        self.tape.len()
    }
    /// Never: an expression has at least one operation.
    pub fn is_empty(&self) -> bool {
        self.tape.is_empty()
    }
    /// Values the evaluation holds at once (its stack's deepest point).
    pub fn stack_depth(&self) -> usize {
        self.depth
    }
    fn eval_env<S: Scalar, E: Env<S>>(&self, e: &E) -> S {
        if self.depth <= INLINE_STACK {
            let mut st = [None; INLINE_STACK];
            run(&self.tape, e, &mut st)
        } else {
            let mut st = vec![None; self.depth];
            run(&self.tape, e, &mut st)
        }
    }
    /// The value at one aircraft's state (a vehicle expression).
    #[inline]
    pub fn eval<S: Scalar>(&self, s: &VehicleAt<S>) -> S {
        self.eval_env(s)
    }
    /// The value at two aircraft's states (a pairwise expression).
    #[inline]
    pub fn eval_pair<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>) -> S {
        self.eval_env(&PairEnv(a, b))
    }
    /// The smallest input set holding every field the expression reads.
    pub fn input_class(&self) -> InputClass {
        let has = |p: &dyn Fn(Field) -> bool| self.fields.iter().any(|&(_, f)| p(f));
        use Field::*;
        let xy = has(&|f| matches!(f, X | Y));
        let acc = has(&|f| matches!(f, Mu | Nx | Nh | Ax | Ay | Ah | BankA | BankB));
        let vel = has(&|f| matches!(f, Vx | Vy | Vh | V | Gamma | Psi));
        let time = has(&|f| matches!(f, Time | Duration));
        match (acc, vel, time, xy) {
            (true, _, _, true) => InputClass::Full,
            (true, _, _, false) => InputClass::Motion,
            (false, true, _, _) => InputClass::Velocity,
            (false, false, true, _) => InputClass::PositionTime,
            _ => InputClass::Position,
        }
    }
}

/// The [`InputSet`] an expression term is declared with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputClass {
    /// [`Position`]
    Position,
    /// [`PositionTime`]
    PositionTime,
    /// [`Velocity`]
    Velocity,
    /// [`Motion`]
    Motion,
    /// [`Full`]
    Full,
    /// [`Duration`] (duration costs)
    Duration,
}
