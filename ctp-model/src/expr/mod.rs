//! Terms without Rust: a small expression language over one aircraft's
//! state (or two aircraft's, for pairwise terms), compiled into declared
//! terms ([`crate::declare`]).
//!
//! ```text
//! "terms": [
//!   {"name": "speed_floor", "kind": "path", "expr": "v - (150 + 0.02*h)",
//!    "lower": 0, "units": "m/s"},
//!   {"name": "load", "kind": "running_cost", "expr": "n_h^2", "weight": 0.01}
//! ]
//! ```
//!
//! An expression is parsed once ([`parse`], hand-written recursive descent;
//! `parse.rs`) into an [`Ast`] whose chains of `+ -` and of `* /` are
//! n-ary nodes, then compiled ([`Expr`], `tape.rs`) against the symbols of
//! its context into a tape of operations in postfix order: constants are
//! folded, symbols resolved to fields of [`VehicleAt`], operations with a
//! constant operand specialised (`x * 0.02` multiplies by an `f64`, as
//! Rust code would), integer powers become `powi`. Evaluation runs the
//! tape with an explicit value stack, generic over [`Scalar`], so exact
//! Jacobians and Hessians come from the same dual numbers as the built-in
//! terms; it allocates nothing (up to [`INLINE_STACK`] pending values).
//! Nothing recurses with the size of an expression: compiling, evaluating,
//! printing and dropping use explicit stacks, and the text is bounded by
//! stated limits ([`MAX_LEN`] bytes, [`MAX_NODES`] nodes, [`MAX_DEPTH`]
//! levels of nesting), each refused with an error naming the term and the
//! limit.
//!
//! ## Language
//! * numbers `150`, `0.02`, `1e-3`; operators `+ - * /`, `^` (also `**`,
//!   right-associative, binds tighter than unary minus: `-x^2 = -(x^2)`);
//!   an integer constant exponent is `powi`, another constant `powf`, a
//!   variable exponent `exp(y ln x)`;
//! * functions `sqrt exp log sin cos tan asin acos atan sinh cosh tanh`
//!   (one argument), `atan2(y, x)` ([`smooth_atan2`]: smooth everywhere but
//!   the origin), and the **nonsmooth** `abs(x)`, `min(x, y)`, `max(x, y)`
//!   (derivatives of the active branch; a kink where the branches meet);
//! * vehicle symbols ([`VEHICLE_SYMBOLS`], SI units): `t` true time, `T`
//!   the duration, `x y h` position, `vx vy vh` velocity, `v gamma psi`
//!   speed and angles, `mu n_x n_h` controls (`mu`, `n_h` not smooth at
//!   zero g), `ax ay ah` acceleration, `A B` the smooth bank forms
//!   `n_h cos(mu)`, `n_h sin(mu)`;
//! * pair symbols ([`PAIR_SYMBOLS`]): `a.x a.y a.h a.t a.T`, the same for
//!   `b`, and `t` the common true time;
//! * constants: `pi`, `g` (the scenario's gravity) and the term's own
//!   `constants` map.
//!
//! ## Input sets
//! The declared term reads only what the expression uses: positions only
//! [`Position`]; with `t`/`T` [`PositionTime`]; with velocity symbols
//! [`Velocity`]; with controls or accelerations [`Motion`] if `x`, `y` are
//! not used, else [`Full`]; a `duration_cost` reads `T` only ([`Duration`]).
//!
//! ## From a scenario to a [`TermSet`]
//! [`term_set`]`(&scenario.terms, &mission)` checks, compiles and declares
//! every [`TermSpec`] of a scenario file; [`validate_specs`] is what
//! `Scenario::validate` runs; [`declare`] does one term.

mod parse;
mod tape;

pub use crate::termspec::{TermKind, TermSpec};
pub use parse::{parse, Ast, AstNode, BinOp, MAX_DEPTH, MAX_LEN, MAX_NODES};
pub use tape::{
    function_names, Context, Expr, Field, InputClass, Who, BUILTIN_CONSTANTS, INLINE_STACK,
    PAIR_SYMBOLS, VEHICLE_SYMBOLS,
};

#[cfg(doc)]
use crate::declare::smooth_atan2;
use crate::declare::{
    pair_term, vehicle_term, Duration, DynPairTerm, DynVehicleTerm, Full, InputSet, Kind, Motion,
    PairTerm, Position, PositionTime, Row, TermSet, VehicleAt, VehicleTerm, Velocity,
};
use crate::mission::Mission;
use crate::scaling::{KM, SPEED, TIME};
use ctp_autodiff::{Out, Scalar};
use std::fmt;
use std::marker::PhantomData;
use std::ops::Range;
use std::sync::Arc;

// ---------------------------------------------------------------------------
// Errors

/// What went wrong in a term (see [`ExprError`]).
#[derive(Clone, Debug, PartialEq)]
pub enum ExprErrorKind {
    /// Malformed expression text.
    Syntax(String),
    /// A symbol that is neither a state symbol nor a constant.
    UnknownSymbol {
        /// The symbol.
        name: String,
        /// The symbols of the context.
        known: Vec<String>,
    },
    /// A function that does not exist.
    UnknownFunction {
        /// The name.
        name: String,
        /// The functions.
        known: Vec<String>,
    },
    /// A function called with the wrong number of arguments.
    Arity {
        /// The function.
        function: String,
        /// Arguments it takes.
        expected: usize,
        /// Arguments given.
        got: usize,
    },
    /// `units` not one of [`UNITS`].
    UnknownUnits(String),
    /// `vehicles` names a vehicle the scenario does not have.
    UnknownVehicle {
        /// The name.
        name: String,
        /// The scenario's vehicles.
        known: Vec<String>,
    },
    /// Any other rule of the term (bounds, weight, name, constants).
    Spec(String),
}

/// An error in a term: the term's name, where in its expression text (byte
/// range), and what. Displays as e.g. `term 'speed_floor': unknown symbol
/// 'vv' at 0..2; known: t, T, x, ...`.
#[derive(Clone, Debug, PartialEq)]
pub struct ExprError {
    /// Term name (empty for a bare [`parse`]).
    pub term: String,
    /// Byte range in the expression text, for errors in the text.
    pub span: Option<Range<usize>>,
    /// What.
    pub kind: ExprErrorKind,
}

impl ExprError {
    fn at(span: Range<usize>, kind: ExprErrorKind) -> Self {
        Self {
            term: String::new(),
            span: Some(span),
            kind,
        }
    }
    fn spec(term: &str, kind: ExprErrorKind) -> Self {
        Self {
            term: term.to_string(),
            span: None,
            kind,
        }
    }
    fn named(mut self, term: &str) -> Self {
        self.term = term.to_string();
        self
    }
}

impl fmt::Display for ExprError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.term.is_empty() {
            write!(f, "term '{}': ", self.term)?;
        }
        let at = |f: &mut fmt::Formatter<'_>| match &self.span {
            Some(s) => write!(f, " at {}..{}", s.start, s.end),
            None => Ok(()),
        };
        match &self.kind {
            ExprErrorKind::Syntax(m) => {
                write!(f, "{m}")?;
                at(f)
            }
            ExprErrorKind::UnknownSymbol { name, known } => {
                write!(f, "unknown symbol '{name}'")?;
                at(f)?;
                write!(f, "; known: {}", known.join(", "))
            }
            ExprErrorKind::UnknownFunction { name, known } => {
                write!(f, "unknown function '{name}'")?;
                at(f)?;
                write!(f, "; known: {}", known.join(", "))
            }
            ExprErrorKind::Arity {
                function,
                expected,
                got,
            } => {
                let s = if *expected == 1 { "" } else { "s" };
                write!(f, "'{function}' takes {expected} argument{s}, got {got}")?;
                at(f)
            }
            ExprErrorKind::UnknownUnits(u) => {
                let known: Vec<String> = UNITS.iter().map(|(n, _, _)| format!("'{n}'")).collect();
                write!(f, "unknown units '{u}'; known: {}", known.join(", "))
            }
            ExprErrorKind::UnknownVehicle { name, known } => write!(
                f,
                "vehicles: '{name}' is not a vehicle (known: {})",
                known.join(", ")
            ),
            ExprErrorKind::Spec(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for ExprError {}

/// A syntax error at `span`.
fn syntax(span: Range<usize>, m: impl Into<String>) -> ExprError {
    ExprError::at(span, ExprErrorKind::Syntax(m.into()))
}

// ---------------------------------------------------------------------------
// Term specifications (the scenario file's `terms`, [`crate::termspec`])

impl TermKind {
    /// The declared kind (`None` for [`TermKind::Pairwise`]).
    pub fn declared(self) -> Option<Kind> {
        Some(match self {
            TermKind::Path => Kind::Path,
            TermKind::Initial => Kind::Initial,
            TermKind::Terminal => Kind::Terminal,
            TermKind::RunningCost => Kind::RunningCost,
            TermKind::TerminalCost => Kind::TerminalCost,
            TermKind::DurationCost => Kind::DurationCost,
            TermKind::Pairwise => return None,
        })
    }
}

/// Units of a constraint row: name, SI units per scaled unit, the name
/// the row carries. The NLP sees `value / scale`.
pub const UNITS: [(&str, f64, &str); 8] = [
    ("", 1.0, ""),
    ("m", KM, "m"),
    ("m/s", SPEED, "m/s"),
    ("s", TIME, "s"),
    ("rad", 1.0, "rad"),
    ("g", 1.0, "g"),
    ("m/s^2", 10.0, "m/s^2"),
    ("m^2", KM * KM, "m^2"),
];

/// A term specification checked and compiled: what [`ExprTerm`] and
/// [`ExprPairTerm`] hold.
#[derive(Clone, Debug)]
pub struct Compiled {
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: TermKind,
    /// The expression.
    pub expr: Expr,
    /// Its row (bounds and scale in SI; a cost: [`Row::cost`]).
    pub row: Row,
    /// Weight of a cost (1 for constraints).
    pub weight: f64,
    /// Vehicles it applies to (`None`: all).
    pub vehicles: Option<Vec<bool>>,
}

/// Names of the built-in terms ([`crate::builtin`]), which user terms may
/// not take (`threat.*` and `nofly.*` cannot be user names: no `.`).
pub const RESERVED_TERM_NAMES: [&str; 9] = [
    "area",
    "envelope",
    "initial",
    "terminal",
    "J_t",
    "J_prd",
    "J_dest",
    "separation",
    "timing",
];

fn valid_name(n: &str) -> bool {
    !n.is_empty()
        && n.bytes()
            .all(|c| c.is_ascii_alphanumeric() || c == b'_' || c == b'-')
}

/// Warnings about terms that read a symbol where it is singular: `mu` is
/// undefined at zero load (`n_h = 0`, where `atan2(B, A)` has no value and
/// jumps by 2 pi), and `n_h = sqrt(A^2 + B^2)` has no derivative there. A
/// cost or row on them rewards or allows the zero-g arcs the optimum has
/// (MODEL.md's numerical notes), where the backends fail; the warning names
/// the smooth form. Terms that do not compile are left to the errors.
pub fn singular_warnings(specs: &[TermSpec], vehicles: &[&str], g: f64) -> Vec<String> {
    let mut out = Vec::new();
    for spec in specs {
        let Ok(c) = compile_spec(spec, vehicles, g) else {
            continue;
        };
        let reads = |f: Field| c.expr.fields().iter().any(|&(_, x)| x == f);
        let what = if spec.kind.is_cost() { "cost" } else { "row" };
        if reads(Field::Mu) {
            out.push(format!(
                "term '{}': this {what} reads mu, which is undefined at zero load (n_h = 0, where the optimum has zero-g arcs): every backend may fail there; write it in the smooth bank forms A = n_h cos(mu), B = n_h sin(mu) (bank effort: `B^2` instead of `mu^2`)",
                spec.name
            ));
        }
        if reads(Field::Nh) {
            out.push(format!(
                "term '{}': this {what} reads n_h = sqrt(A^2 + B^2), which has no derivative at zero load: write `A^2 + B^2` for n_h^2",
                spec.name
            ));
        }
    }
    out
}

/// Check and compile one term against the scenario's vehicle names and
/// gravity. Errors name the term.
pub fn compile_spec(spec: &TermSpec, vehicles: &[&str], g: f64) -> Result<Compiled, ExprError> {
    let name = spec.name.as_str();
    let bad = |m: String| ExprError::spec(name, ExprErrorKind::Spec(m));
    check_names(spec)?;
    let cx = Context {
        pair: spec.kind == TermKind::Pairwise,
        constants: &spec.constants,
        g,
    };
    let expr = Expr::new(&spec.expr, &cx).map_err(|e| e.named(name))?;
    if let (Some(c), true) = (expr.constant(), expr.fields().is_empty()) {
        return Err(bad(format!(
            "the expression reads no state symbol (it is the constant {c})"
        )));
    }
    if spec.kind == TermKind::DurationCost
        && expr
            .fields()
            .iter()
            .any(|&(_, f)| f != Field::Duration && f != Field::Time)
    {
        return Err(bad(
            "a duration_cost reads the duration T only (t = T there)".into(),
        ));
    }
    let row = spec_row(spec)?;
    let weight = match spec.weight {
        Some(w) if !w.is_finite() => return Err(bad(format!("weight: {w} is not finite"))),
        Some(w) => w,
        None => 1.0,
    };
    let applies = applies_to(spec, vehicles)?;
    Ok(Compiled {
        name: name.to_string(),
        kind: spec.kind,
        expr,
        row,
        weight,
        vehicles: applies,
    })
}

/// The term's name and its constants' names and values.
fn check_names(spec: &TermSpec) -> Result<(), ExprError> {
    let name = spec.name.as_str();
    let bad = |m: String| ExprError::spec(name, ExprErrorKind::Spec(m));
    if !valid_name(name) {
        return Err(bad(format!(
            "name {name:?} must be non-empty letters, digits, '_' or '-'"
        )));
    }
    if RESERVED_TERM_NAMES.contains(&name) {
        return Err(bad(format!(
            "name '{name}' is a built-in term's (reserved: {})",
            RESERVED_TERM_NAMES.join(", ")
        )));
    }
    let reserved = |c: &str| {
        VEHICLE_SYMBOLS.iter().any(|s| s.0 == c)
            || PAIR_SYMBOLS.iter().any(|s| s.0 == c)
            || BUILTIN_CONSTANTS.contains(&c)
            || function_names().contains(&c)
    };
    for (c, v) in &spec.constants {
        let ok = c.starts_with(|ch: char| ch.is_ascii_alphabetic() || ch == '_')
            && c.bytes().all(|ch| ch.is_ascii_alphanumeric() || ch == b'_');
        if !ok {
            return Err(bad(format!("constants: {c:?} is not a name")));
        }
        if reserved(c) {
            return Err(bad(format!(
                "constants: '{c}' is a symbol or function of the language"
            )));
        }
        if !v.is_finite() {
            return Err(bad(format!("constants.{c}: {v} is not finite")));
        }
    }
    Ok(())
}

/// The declared row of a term: a cost's (no bounds, no units) or a
/// constraint's bounds in its units.
fn spec_row(spec: &TermSpec) -> Result<Row, ExprError> {
    let name = spec.name.as_str();
    let bad = |m: String| ExprError::spec(name, ExprErrorKind::Spec(m));
    if spec.kind.is_cost() {
        if spec.lower.is_some() || spec.upper.is_some() {
            return Err(bad(format!(
                "a {} has no lower or upper bound (it is minimized)",
                spec.kind.name()
            )));
        }
        if !spec.units.is_empty() {
            return Err(bad(format!(
                "units apply to constraints, not to a {}",
                spec.kind.name()
            )));
        }
        Ok(Row::cost(name))
    } else {
        if spec.weight.is_some() {
            return Err(bad(format!(
                "weight applies to costs, not to a {} constraint",
                spec.kind.name()
            )));
        }
        let Some(&(_, scale, unit)) = UNITS.iter().find(|u| u.0 == spec.units) else {
            return Err(ExprError::spec(
                name,
                ExprErrorKind::UnknownUnits(spec.units.clone()),
            ));
        };
        let (lo, hi) = (
            spec.lower.unwrap_or(f64::NEG_INFINITY),
            spec.upper.unwrap_or(f64::INFINITY),
        );
        if spec.lower.is_none() && spec.upper.is_none() {
            return Err(bad("a constraint needs a lower or an upper bound".into()));
        }
        for (k, v) in [("lower", spec.lower), ("upper", spec.upper)] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(bad(format!("{k}: {v} is not finite")));
            }
        }
        if lo > hi {
            return Err(bad(format!("lower {lo} > upper {hi}")));
        }
        Ok(Row::between(name, lo, hi).scale(scale).unit(unit))
    }
}

/// The vehicles a term applies to (`None`: all), by the scenario's names.
fn applies_to(spec: &TermSpec, vehicles: &[&str]) -> Result<Option<Vec<bool>>, ExprError> {
    let name = spec.name.as_str();
    let bad = |m: String| ExprError::spec(name, ExprErrorKind::Spec(m));
    match &spec.vehicles {
        None => Ok(None),
        Some(list) => {
            let mut on = vec![false; vehicles.len()];
            for v in list {
                match vehicles.iter().position(|n| n == v) {
                    Some(j) => on[j] = true,
                    None => {
                        return Err(ExprError::spec(
                            name,
                            ExprErrorKind::UnknownVehicle {
                                name: v.clone(),
                                known: vehicles.iter().map(|s| s.to_string()).collect(),
                            },
                        ))
                    }
                }
            }
            if list.is_empty() {
                return Err(bad("vehicles: the list is empty".into()));
            }
            Ok(Some(on))
        }
    }
}

/// Check every term of a scenario: each compiles, and names are unique.
/// Returns `(index, error)` for every bad term.
pub fn validate_specs(specs: &[TermSpec], vehicles: &[&str], g: f64) -> Vec<(usize, ExprError)> {
    let mut errs = Vec::new();
    for (i, s) in specs.iter().enumerate() {
        if let Some(first) = specs[..i].iter().position(|o| o.name == s.name) {
            errs.push((
                i,
                ExprError::spec(
                    &s.name,
                    ExprErrorKind::Spec(format!("duplicate name (first at terms[{first}])")),
                ),
            ));
            continue;
        }
        if let Err(e) = compile_spec(s, vehicles, g) {
            errs.push((i, e));
        }
    }
    errs
}

// ---------------------------------------------------------------------------
// Declared terms

/// An expression term over one aircraft's state, declared with input set
/// `I` (picked by [`declare`] from the symbols the expression reads).
pub struct ExprTerm<I> {
    c: Compiled,
    _inputs: PhantomData<fn() -> I>,
}

impl<I: InputSet> ExprTerm<I> {
    /// Wrap a compiled vehicle term. Panics if it is pairwise or reads a
    /// field `I` does not provide.
    pub fn new(c: Compiled) -> Self {
        assert!(c.kind != TermKind::Pairwise, "ExprTerm of a pairwise term");
        let i = I::INPUTS;
        for &(_, f) in c.expr.fields() {
            use Field::*;
            let ok = match f {
                X | Y => i.position_xy,
                H => i.position_h,
                Time | Duration => i.duration,
                Vx | Vy | Vh | V | Gamma | Psi => i.velocity,
                _ => i.acceleration,
            };
            assert!(ok, "term '{}': input set lacks {f:?}", c.name);
        }
        Self {
            c,
            _inputs: PhantomData,
        }
    }
    /// The compiled term.
    pub fn compiled(&self) -> &Compiled {
        &self.c
    }
}

impl<I: InputSet> VehicleTerm for ExprTerm<I> {
    type Inputs = I;
    fn name(&self) -> &str {
        &self.c.name
    }
    fn kind(&self) -> Kind {
        self.c.kind.declared().expect("vehicle term")
    }
    fn applies(&self, j: usize) -> bool {
        self.c.vehicles.as_ref().is_none_or(|v| v[j])
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![self.c.row.clone()]
    }
    #[inline]
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let v = self.c.expr.eval(s);
        if self.c.kind.is_cost() {
            out.set(0, v * self.c.weight);
        } else {
            out.set(0, v);
        }
    }
}

/// An expression term over two aircraft at a common true time.
pub struct ExprPairTerm {
    c: Compiled,
}

impl ExprPairTerm {
    /// Wrap a compiled pairwise term. Panics if it is not pairwise.
    pub fn new(c: Compiled) -> Self {
        assert!(
            c.kind == TermKind::Pairwise,
            "ExprPairTerm of a vehicle term"
        );
        Self { c }
    }
}

impl PairTerm for ExprPairTerm {
    fn name(&self) -> &str {
        &self.c.name
    }
    fn applies(&self, j: usize, k: usize) -> bool {
        self.c.vehicles.as_ref().is_none_or(|v| v[j] && v[k])
    }
    fn rows(&self, _j: usize, _k: usize) -> Vec<Row> {
        vec![self.c.row.clone()]
    }
    #[inline]
    fn eval<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, self.c.expr.eval_pair(a, b));
    }
}

/// A declared expression term, as the framework holds it.
#[derive(Clone)]
pub enum TermHandle {
    /// A vehicle term (path, initial, terminal, costs).
    Vehicle(Arc<dyn DynVehicleTerm>),
    /// A pairwise term.
    Pair(Arc<dyn DynPairTerm>),
}

/// Declare a compiled term with the input set its expression needs.
pub fn declare_compiled(c: Compiled) -> TermHandle {
    if c.kind == TermKind::Pairwise {
        return TermHandle::Pair(pair_term(ExprPairTerm::new(c)));
    }
    let class = if c.kind == TermKind::DurationCost {
        InputClass::Duration
    } else {
        c.expr.input_class()
    };
    TermHandle::Vehicle(match class {
        InputClass::Position => vehicle_term(ExprTerm::<Position>::new(c)),
        InputClass::PositionTime => vehicle_term(ExprTerm::<PositionTime>::new(c)),
        InputClass::Velocity => vehicle_term(ExprTerm::<Velocity>::new(c)),
        InputClass::Motion => vehicle_term(ExprTerm::<Motion>::new(c)),
        InputClass::Full => vehicle_term(ExprTerm::<Full>::new(c)),
        InputClass::Duration => vehicle_term(ExprTerm::<Duration>::new(c)),
    })
}

/// Check, compile and declare one term of `mission`.
pub fn declare(spec: &TermSpec, mission: &Mission) -> Result<TermHandle, ExprError> {
    let names: Vec<&str> = mission.vehicles.iter().map(|v| v.name.as_str()).collect();
    Ok(declare_compiled(compile_spec(spec, &names, mission.g)?))
}

/// The user terms of a scenario (`Scenario::terms`) as a [`TermSet`], in
/// order: add it to the built-in terms with [`TermSet::extend`].
pub fn term_set(specs: &[TermSpec], mission: &Mission) -> Result<TermSet, ExprError> {
    let names: Vec<&str> = mission.vehicles.iter().map(|v| v.name.as_str()).collect();
    if let Some((_, e)) = validate_specs(specs, &names, mission.g).into_iter().next() {
        return Err(e);
    }
    let mut set = TermSet::default();
    for s in specs {
        match declare(s, mission)? {
            TermHandle::Vehicle(t) => set.vehicle.push(t),
            TermHandle::Pair(t) => set.pair.push(t),
        }
    }
    Ok(set)
}
