//! Recording a term's arithmetic as an expression graph: [`Traced`], a
//! [`Scalar`] whose operations are written to a tape, so that a term
//! written once (generic over the scalar) is also exported as an
//! expression, e.g. to an AMPL `.nl` file ([`crate::nl`]), without being
//! written a second time. This is operator-overloading tracing as in
//! ADOL-C's taping (Griewank & Walther, *Evaluating Derivatives*, 2nd ed.,
//! SIAM 2008, ch. 6) with value numbering on the tape (a node that already
//! exists is reused), so that shared subexpressions stay shared.
//!
//! A recorded graph is only as global as the term's code: a term that
//! branches on the *value* of a variable (`x.real() < 0.0`, a comparison of
//! two scalars) would record the branch taken at the recording point only.
//! The tape notices such reads ([`Traced`]'s `re`, comparisons, `signum`)
//! and the recording of that term fails, naming it. Terms branch through
//! [`select_less`] instead (an if-then-else that [`Traced`] records with
//! both branches, `f64` and dual numbers evaluate as a plain `if`), and
//! [`atan2`] gives the exact two-argument arctangent to the tape where a
//! term computes it by octants.
//!
//! (The file is longer than most: the bulk is the trait implementations
//! that num-dual's `DualNum` asks of a scalar, kept beside the tape they
//! write to.)

use crate::term::Scalar;
use num_dual::{DualNum, DualStruct, Mappable};
use num_traits::{FromPrimitive, Inv, Num, One, Signed, Zero};
use std::any::Any;
use std::cell::RefCell;
use std::collections::HashMap;
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// An argument of a node: another node or a constant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Arg {
    /// Node `i` of the tape (the first nodes are the variables).
    Node(u32),
    /// A constant.
    Const(f64),
}

/// Functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Fn1 {
    Neg,
    Abs,
    Sqrt,
    Exp,
    Log,
    Log10,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Asinh,
    Acosh,
    Atanh,
}

/// Functions of two arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Fn2 {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Atan2,
}

/// One operation on the tape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Node {
    /// Decision variable `i` (global index).
    Var(u32),
    /// `f(a)`.
    F1(Fn1, Arg),
    /// `f(a, b)`.
    F2(Fn2, Arg, Arg),
    /// `if a < b { then } else { otherwise }`.
    IfLess(Arg, Arg, Arg, Arg),
}

impl Fn1 {
    /// The value in `f64` (what the node computes).
    pub fn apply(self, a: f64) -> f64 {
        match self {
            Fn1::Neg => -a,
            Fn1::Abs => a.abs(),
            Fn1::Sqrt => a.sqrt(),
            Fn1::Exp => a.exp(),
            Fn1::Log => a.ln(),
            Fn1::Log10 => a.log10(),
            Fn1::Sin => a.sin(),
            Fn1::Cos => a.cos(),
            Fn1::Tan => a.tan(),
            Fn1::Asin => a.asin(),
            Fn1::Acos => a.acos(),
            Fn1::Atan => a.atan(),
            Fn1::Sinh => a.sinh(),
            Fn1::Cosh => a.cosh(),
            Fn1::Tanh => a.tanh(),
            Fn1::Asinh => a.asinh(),
            Fn1::Acosh => a.acosh(),
            Fn1::Atanh => a.atanh(),
        }
    }
    /// The same function of any scalar (for evaluating a graph).
    pub fn eval<S: Scalar>(self, a: S) -> S {
        match self {
            Fn1::Neg => -a,
            Fn1::Abs => a.abs(),
            Fn1::Sqrt => a.sqrt(),
            Fn1::Exp => a.exp(),
            Fn1::Log => a.ln(),
            Fn1::Log10 => a.log10(),
            Fn1::Sin => a.sin(),
            Fn1::Cos => a.cos(),
            Fn1::Tan => a.tan(),
            Fn1::Asin => a.asin(),
            Fn1::Acos => a.acos(),
            Fn1::Atan => a.atan(),
            Fn1::Sinh => a.sinh(),
            Fn1::Cosh => a.cosh(),
            Fn1::Tanh => a.tanh(),
            Fn1::Asinh => a.asinh(),
            Fn1::Acosh => a.acosh(),
            Fn1::Atanh => a.atanh(),
        }
    }
}

impl Fn2 {
    /// The value in `f64`.
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Fn2::Add => a + b,
            Fn2::Sub => a - b,
            Fn2::Mul => a * b,
            Fn2::Div => a / b,
            Fn2::Pow => a.powf(b),
            Fn2::Atan2 => a.atan2(b),
        }
    }
    /// The same function of any scalar. A constant integer exponent is a
    /// `powi` (exact for a negative base, like C's `pow`).
    pub fn eval<S: Scalar>(self, a: S, b: S, b_const: Option<f64>) -> S {
        match self {
            Fn2::Add => a + b,
            Fn2::Sub => a - b,
            Fn2::Mul => a * b,
            Fn2::Div => a / b,
            Fn2::Pow => match b_const {
                Some(p) if p.fract() == 0.0 && p.abs() <= 64.0 => a.powi(p as i32),
                Some(p) => a.powf(p),
                None => a.powd(b),
            },
            Fn2::Atan2 => atan2_by_octant(a, b),
        }
    }
}

/// `atan2(y, x)` of any scalar with finite derivatives off the origin (an
/// `atan` of the smaller over the larger component): how a graph's
/// `atan2` node is evaluated with dual numbers.
pub fn atan2_by_octant<S: Scalar>(y: S, x: S) -> S {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (xr, yr) = (x.real(), y.real());
    if xr == 0.0 && yr == 0.0 {
        return y * 0.0;
    }
    if xr.abs() >= yr.abs() {
        let base = (y / x).atan();
        if xr > 0.0 {
            base
        } else if yr >= 0.0 {
            base + PI
        } else {
            base - PI
        }
    } else if yr > 0.0 {
        -(x / y).atan() + FRAC_PI_2
    } else {
        -(x / y).atan() - FRAC_PI_2
    }
}

const CONST: u32 = u32::MAX;

/// The recording scalar: a value (at the recording point) and the tape
/// node that computes it, or a constant.
#[derive(Clone, Copy, Debug)]
pub struct Traced {
    v: f64,
    id: u32,
}

impl Traced {
    /// A constant.
    pub fn constant(v: f64) -> Self {
        Self { v, id: CONST }
    }
    /// The value at the recording point.
    pub fn value(&self) -> f64 {
        self.v
    }
    /// The argument this scalar is (a node or a constant).
    pub fn arg(&self) -> Arg {
        if self.id == CONST {
            Arg::Const(self.v)
        } else {
            Arg::Node(self.id)
        }
    }
    fn is_const(&self) -> bool {
        self.id == CONST
    }
    fn is(&self, c: f64) -> bool {
        self.id == CONST && self.v == c
    }
}

/// What the tape noticed in the term being recorded.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Flags {
    /// The term read the value of a variable-dependent scalar (a branch).
    pub observed: bool,
    /// An operation the graph has no node for.
    pub unsupported: Option<&'static str>,
}

/// The tape of a recording.
#[derive(Default)]
pub(crate) struct Tape {
    pub nodes: Vec<Node>,
    index: HashMap<[u64; 9], u32>,
    pub flags: Flags,
}

fn arg_key(a: Arg) -> [u64; 2] {
    match a {
        Arg::Node(i) => [1, i as u64],
        Arg::Const(c) => [2, c.to_bits()],
    }
}

fn node_key(n: &Node) -> [u64; 9] {
    let (tag, list): (u64, [Option<Arg>; 4]) = match *n {
        Node::Var(i) => (1 + ((i as u64) << 8), [None; 4]),
        Node::F1(f, a) => (2 + f as u64, [Some(a), None, None, None]),
        Node::F2(f, a, b) => (100 + f as u64, [Some(a), Some(b), None, None]),
        Node::IfLess(a, b, t, e) => (200, [Some(a), Some(b), Some(t), Some(e)]),
    };
    let mut k = [0u64; 9];
    k[0] = tag;
    for (slot, a) in list.iter().enumerate() {
        if let Some(a) = a {
            let [t, v] = arg_key(*a);
            k[1 + 2 * slot] = t;
            k[2 + 2 * slot] = v;
        }
    }
    k
}

thread_local! {
    static TAPE: RefCell<Option<Tape>> = const { RefCell::new(None) };
}

/// Start recording on this thread with `values.len()` variables at
/// `values`; returns the variables.
pub(crate) fn start(values: &[f64]) -> Vec<Traced> {
    let mut tape = Tape::default();
    let vars = values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let node = Node::Var(i as u32);
            tape.index.insert(node_key(&node), i as u32);
            tape.nodes.push(node);
            Traced { v, id: i as u32 }
        })
        .collect();
    TAPE.with(|t| *t.borrow_mut() = Some(tape));
    vars
}

/// The flags of the term recorded since the last call, cleared.
pub(crate) fn take_flags() -> Flags {
    TAPE.with(|t| {
        t.borrow_mut()
            .as_mut()
            .map(|tape| std::mem::take(&mut tape.flags))
            .unwrap_or_default()
    })
}

/// End the recording: the tape.
pub(crate) fn finish() -> Tape {
    TAPE.with(|t| t.borrow_mut().take()).unwrap_or_default()
}

/// `f` of the nodes recorded so far (none when not recording).
pub(crate) fn with_nodes<R>(f: impl FnOnce(&[Node]) -> R) -> R {
    TAPE.with(|t| match t.borrow().as_ref() {
        Some(tape) => f(&tape.nodes),
        None => f(&[]),
    })
}

fn with_tape(f: impl FnOnce(&mut Tape)) {
    TAPE.with(|t| {
        if let Some(tape) = t.borrow_mut().as_mut() {
            f(tape)
        }
    })
}

fn observe() {
    with_tape(|t| t.flags.observed = true);
}

fn unsupported(what: &'static str) {
    with_tape(|t| {
        t.flags.unsupported.get_or_insert(what);
    });
}

/// The node `n` with value `v` (an existing equal node is reused).
fn push(n: Node, v: f64) -> Traced {
    let mut id = None;
    with_tape(|t| {
        let key = node_key(&n);
        let next = t.nodes.len() as u32;
        let i = *t.index.entry(key).or_insert(next);
        if i == next {
            t.nodes.push(n);
        }
        id = Some(i);
    });
    match id {
        Some(id) => Traced { v, id },
        // (no recording on this thread: a variable-dependent scalar
        // cannot exist then; keep the value)
        None => Traced::constant(v),
    }
}

fn f1(f: Fn1, a: Traced, v: f64) -> Traced {
    if a.is_const() {
        return Traced::constant(v);
    }
    push(Node::F1(f, a.arg()), v)
}

fn f2(f: Fn2, a: Traced, b: Traced, v: f64) -> Traced {
    if a.is_const() && b.is_const() {
        return Traced::constant(v);
    }
    // exact identities only (the value is what f64 arithmetic gives)
    match f {
        Fn2::Add if a.is(0.0) => return b,
        Fn2::Add | Fn2::Sub if b.is(0.0) => return a,
        Fn2::Mul if a.is(1.0) => return b,
        Fn2::Mul | Fn2::Div if b.is(1.0) => return a,
        // x * 0: zero with zero derivatives wherever x is finite
        Fn2::Mul if a.is(0.0) || b.is(0.0) => return Traced::constant(0.0),
        Fn2::Pow if b.is(1.0) => return a,
        _ => {}
    }
    push(Node::F2(f, a.arg(), b.arg()), v)
}

fn bin(f: Fn2, a: Traced, b: Traced) -> Traced {
    f2(f, a, b, f.apply(a.v, b.v))
}

/// `if a < b { then() } else { otherwise() }`, with both branches recorded
/// when the scalar is [`Traced`] (and only the one taken computed
/// otherwise). The way a term branches on a variable's value and stays
/// exportable.
pub fn select_less<S: Scalar>(
    a: S,
    b: S,
    then: impl FnOnce() -> S,
    otherwise: impl FnOnce() -> S,
) -> S {
    let (Some(ta), Some(tb)) = (as_traced(&a), as_traced(&b)) else {
        return if a.real() < b.real() {
            then()
        } else {
            otherwise()
        };
    };
    if ta.is_const() && tb.is_const() {
        return if ta.v < tb.v { then() } else { otherwise() };
    }
    let (Some(t), Some(e)) = (as_traced(&then()), as_traced(&otherwise())) else {
        unreachable!("a Traced closure returns Traced");
    };
    let v = if ta.v < tb.v { t.v } else { e.v };
    let out = if t.arg() == e.arg() {
        t
    } else {
        push(Node::IfLess(ta.arg(), tb.arg(), t.arg(), e.arg()), v)
    };
    from_traced(out)
}

/// The exact `atan2(y, x)` as one node when the scalar is [`Traced`]
/// (`None` otherwise): for a term that computes it by octants (branches
/// on the values) to keep finite derivatives with dual numbers.
pub fn atan2<S: Scalar>(y: S, x: S) -> Option<S> {
    let (ty, tx) = (as_traced(&y)?, as_traced(&x)?);
    Some(from_traced(bin(Fn2::Atan2, ty, tx)))
}

/// Whether `S` is the recording scalar.
pub fn is_traced<S: Scalar>() -> bool {
    std::any::TypeId::of::<S>() == std::any::TypeId::of::<Traced>()
}

fn as_traced<S: 'static>(s: &S) -> Option<Traced> {
    // (a constant test per scalar type: free for f64 and dual numbers)
    if std::any::TypeId::of::<S>() != std::any::TypeId::of::<Traced>() {
        return None;
    }
    (s as &dyn Any).downcast_ref::<Traced>().copied()
}

fn from_traced<S: 'static + Copy>(t: Traced) -> S {
    *(&t as &dyn Any)
        .downcast_ref::<S>()
        .expect("called only when S is Traced")
}

// ---------------------------------------------------------------------------
// The arithmetic of num-dual's DualNum, recorded.

/// The five impls of one binary operator: `Traced op Traced`,
/// `Traced op &Traced`, `Traced op f64` and the two assignments, all
/// through `$op(a, b)`.
macro_rules! binop {
    ($tr:ident, $m:ident, $atr:ident, $am:ident, $op:expr) => {
        impl $tr for Traced {
            type Output = Traced;
            fn $m(self, o: Traced) -> Traced {
                ($op)(self, o)
            }
        }
        impl $tr<&Traced> for Traced {
            type Output = Traced;
            fn $m(self, o: &Traced) -> Traced {
                ($op)(self, *o)
            }
        }
        impl $tr<f64> for Traced {
            type Output = Traced;
            fn $m(self, o: f64) -> Traced {
                ($op)(self, Traced::constant(o))
            }
        }
        impl $atr for Traced {
            fn $am(&mut self, o: Traced) {
                *self = ($op)(*self, o);
            }
        }
        impl $atr<f64> for Traced {
            fn $am(&mut self, o: f64) {
                *self = ($op)(*self, Traced::constant(o));
            }
        }
    };
}

binop!(Add, add, AddAssign, add_assign, |a, b| bin(Fn2::Add, a, b));
binop!(Sub, sub, SubAssign, sub_assign, |a, b| bin(Fn2::Sub, a, b));
binop!(Mul, mul, MulAssign, mul_assign, |a, b| bin(Fn2::Mul, a, b));
binop!(Div, div, DivAssign, div_assign, |a, b| bin(Fn2::Div, a, b));
binop!(Rem, rem, RemAssign, rem_assign, rem);

/// `%` of two constants (a traced remainder is not recorded).
fn rem(a: Traced, b: Traced) -> Traced {
    if !(a.is_const() && b.is_const()) {
        unsupported("remainder (%)");
    }
    Traced::constant(a.v % b.v)
}

impl Neg for Traced {
    type Output = Traced;
    fn neg(self) -> Traced {
        f1(Fn1::Neg, self, -self.v)
    }
}

impl PartialEq for Traced {
    fn eq(&self, o: &Traced) -> bool {
        if !(self.is_const() && o.is_const()) {
            observe();
        }
        self.v == o.v
    }
}
impl PartialEq<f64> for Traced {
    fn eq(&self, o: &f64) -> bool {
        if !self.is_const() {
            observe();
        }
        self.v == *o
    }
}
impl PartialOrd for Traced {
    fn partial_cmp(&self, o: &Traced) -> Option<std::cmp::Ordering> {
        if !(self.is_const() && o.is_const()) {
            observe();
        }
        self.v.partial_cmp(&o.v)
    }
}
impl PartialOrd<f64> for Traced {
    fn partial_cmp(&self, o: &f64) -> Option<std::cmp::Ordering> {
        if !self.is_const() {
            observe();
        }
        self.v.partial_cmp(o)
    }
}

impl fmt::Display for Traced {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.v)
    }
}

impl From<f64> for Traced {
    fn from(v: f64) -> Self {
        Traced::constant(v)
    }
}

impl Zero for Traced {
    fn zero() -> Self {
        Traced::constant(0.0)
    }
    fn is_zero(&self) -> bool {
        *self == 0.0
    }
}
impl One for Traced {
    fn one() -> Self {
        Traced::constant(1.0)
    }
}
impl Num for Traced {
    type FromStrRadixErr = <f64 as Num>::FromStrRadixErr;
    fn from_str_radix(s: &str, radix: u32) -> Result<Self, Self::FromStrRadixErr> {
        f64::from_str_radix(s, radix).map(Traced::constant)
    }
}
impl Signed for Traced {
    fn abs(&self) -> Self {
        f1(Fn1::Abs, *self, self.v.abs())
    }
    fn abs_sub(&self, o: &Self) -> Self {
        select_less(*self, *o, || Traced::constant(0.0), || *self - *o)
    }
    fn signum(&self) -> Self {
        if !self.is_const() {
            observe();
        }
        Traced::constant(self.v.signum())
    }
    fn is_positive(&self) -> bool {
        *self > 0.0
    }
    fn is_negative(&self) -> bool {
        *self < 0.0
    }
}
impl Inv for Traced {
    type Output = Traced;
    fn inv(self) -> Traced {
        self.recip()
    }
}
impl Sum for Traced {
    fn sum<I: Iterator<Item = Traced>>(iter: I) -> Self {
        iter.fold(Traced::constant(0.0), |a, b| a + b)
    }
}
impl Product for Traced {
    fn product<I: Iterator<Item = Traced>>(iter: I) -> Self {
        iter.fold(Traced::constant(1.0), |a, b| a * b)
    }
}
impl FromPrimitive for Traced {
    fn from_i64(n: i64) -> Option<Self> {
        Some(Traced::constant(n as f64))
    }
    fn from_u64(n: u64) -> Option<Self> {
        Some(Traced::constant(n as f64))
    }
    fn from_f64(n: f64) -> Option<Self> {
        Some(Traced::constant(n))
    }
}
impl DualStruct for Traced {
    type Real = f64;
    type Inner = f64;
    fn re(&self) -> f64 {
        if !self.is_const() {
            observe();
        }
        self.v
    }
    fn from_inner(inner: &f64) -> Self {
        Traced::constant(*inner)
    }
}
impl Mappable<Traced> for Traced {
    type Output<O> = O;
    fn map_dual<M: Fn(Traced) -> O, O>(self, f: M) -> O {
        f(self)
    }
}

impl Traced {
    fn un(self, f: Fn1) -> Self {
        f1(f, self, f.apply(self.v))
    }
    fn pow_c(self, p: f64, v: f64) -> Self {
        f2(Fn2::Pow, self, Traced::constant(p), v)
    }
}

impl DualNum for Traced {
    type Primitive = f64;
    const NDERIV: usize = 0;
    type InnerDual = f64;
    fn from_re(re: f64) -> Self {
        Traced::constant(re)
    }
    fn scale(self, factor: &f64) -> Self {
        self * *factor
    }
    fn recip(&self) -> Self {
        f2(Fn2::Div, Traced::constant(1.0), *self, self.v.recip())
    }
    fn powi(&self, n: i32) -> Self {
        if n == 0 {
            return Traced::constant(1.0);
        }
        self.pow_c(n as f64, self.v.powi(n))
    }
    fn powf(&self, n: f64) -> Self {
        self.pow_c(n, self.v.powf(n))
    }
    fn sqrt(&self) -> Self {
        self.un(Fn1::Sqrt)
    }
    fn cbrt(&self) -> Self {
        let x = *self;
        select_less(
            x,
            Traced::constant(0.0),
            || -(-x).pow_c(1.0 / 3.0, (-x.v).cbrt()),
            || x.pow_c(1.0 / 3.0, x.v.cbrt()),
        )
    }
    fn exp(&self) -> Self {
        self.un(Fn1::Exp)
    }
    fn exp2(&self) -> Self {
        f2(Fn2::Pow, Traced::constant(2.0), *self, self.v.exp2())
    }
    fn exp_m1(&self) -> Self {
        let e = self.un(Fn1::Exp);
        f2(Fn2::Sub, e, Traced::constant(1.0), self.v.exp_m1())
    }
    fn ln(&self) -> Self {
        self.un(Fn1::Log)
    }
    fn log(&self, base: f64) -> Self {
        f2(
            Fn2::Div,
            self.un(Fn1::Log),
            Traced::constant(base.ln()),
            self.v.log(base),
        )
    }
    fn log2(&self) -> Self {
        f2(
            Fn2::Div,
            self.un(Fn1::Log),
            Traced::constant(std::f64::consts::LN_2),
            self.v.log2(),
        )
    }
    fn log10(&self) -> Self {
        self.un(Fn1::Log10)
    }
    fn ln_1p(&self) -> Self {
        let s = *self + 1.0;
        f1(Fn1::Log, s, self.v.ln_1p())
    }
    fn sin(&self) -> Self {
        self.un(Fn1::Sin)
    }
    fn cos(&self) -> Self {
        self.un(Fn1::Cos)
    }
    fn tan(&self) -> Self {
        self.un(Fn1::Tan)
    }
    fn sin_cos(&self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
    fn asin(&self) -> Self {
        self.un(Fn1::Asin)
    }
    fn acos(&self) -> Self {
        self.un(Fn1::Acos)
    }
    fn atan(&self) -> Self {
        self.un(Fn1::Atan)
    }
    fn atan2(&self, other: Self) -> Self {
        bin(Fn2::Atan2, *self, other)
    }
    fn sinh(&self) -> Self {
        self.un(Fn1::Sinh)
    }
    fn cosh(&self) -> Self {
        self.un(Fn1::Cosh)
    }
    fn tanh(&self) -> Self {
        self.un(Fn1::Tanh)
    }
    fn asinh(&self) -> Self {
        self.un(Fn1::Asinh)
    }
    fn acosh(&self) -> Self {
        self.un(Fn1::Acosh)
    }
    fn atanh(&self) -> Self {
        self.un(Fn1::Atanh)
    }
    fn sph_j0(&self) -> Self {
        self.bessel("sph_j0", |v| v.sph_j0())
    }
    fn sph_j1(&self) -> Self {
        self.bessel("sph_j1", |v| v.sph_j1())
    }
    fn sph_j2(&self) -> Self {
        self.bessel("sph_j2", |v| v.sph_j2())
    }
    fn mul_add(&self, a: Self, b: Self) -> Self {
        *self * a + b
    }
    fn powd(&self, exp: Self) -> Self {
        bin(Fn2::Pow, *self, exp)
    }
}

impl Traced {
    fn bessel(&self, what: &'static str, f: impl Fn(f64) -> f64) -> Self {
        if !self.is_const() {
            unsupported(what);
        }
        Traced::constant(f(self.v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(n: usize, f: impl FnOnce(&[Traced]) -> Traced) -> (Tape, Traced) {
        let x = start(&vec![0.5; n]);
        let out = f(&x);
        (finish(), out)
    }

    #[test]
    fn equal_subexpressions_are_one_node_and_constants_fold() {
        let (tape, out) = record(2, |x| {
            let a = x[0] * x[1];
            let b = x[0] * x[1];
            a + b * (Traced::constant(2.0) * 3.0)
        });
        // x0, x1, x0*x1, (x0*x1)*6, sum
        assert_eq!(tape.nodes.len(), 5);
        assert_eq!(
            tape.nodes[3],
            Node::F2(Fn2::Mul, Arg::Node(2), Arg::Const(6.0))
        );
        assert_eq!(out.value(), 0.25 + 0.25 * 6.0);
    }

    #[test]
    fn a_branch_on_a_value_is_noticed_and_select_records_both_sides() {
        let x = start(&[0.5]);
        let _ = if x[0].real() < 1.0 { x[0] } else { -x[0] };
        assert!(take_flags().observed);
        let y = select_less(x[0], Traced::constant(1.0), || x[0].sqrt(), || -x[0]);
        assert!(!take_flags().observed);
        let tape = finish();
        assert!(matches!(
            tape.nodes[y.id as usize],
            Node::IfLess(Arg::Node(0), Arg::Const(1.0), Arg::Node(_), Arg::Node(_))
        ));
        assert_eq!(y.value(), 0.5f64.sqrt());
    }

    #[test]
    fn select_with_plain_numbers_takes_one_branch() {
        let v = select_less(0.5, 1.0, || 1.0, || panic!("not evaluated"));
        assert_eq!(v, 1.0);
        assert!(atan2(1.0, 2.0).is_none());
        assert!(!is_traced::<f64>() && is_traced::<Traced>());
    }
}
