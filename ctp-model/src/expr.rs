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
//! An expression is parsed once ([`parse`], hand-written recursive descent)
//! into an [`Ast`], then compiled ([`Expr`]) against the symbols of its
//! context: constants are folded, symbols resolved to fields of
//! [`VehicleAt`], operations with a constant operand specialised (`x *
//! 0.02` multiplies by an `f64`, as Rust code would), integer powers become
//! `powi`. Evaluation is a recursive walk of that tree, generic over
//! [`Scalar`], so exact Jacobians and Hessians come from the same dual
//! numbers as the built-in terms; it allocates nothing.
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

use crate::declare::{
    pair_term, smooth_atan2, vehicle_term, Duration, DynPairTerm, DynVehicleTerm, Full, InputSet,
    Kind, Motion, PairTerm, Position, PositionTime, Row, TermSet, VehicleAt, VehicleTerm, Velocity,
};
use crate::mission::Mission;
use crate::scaling::{KM, SPEED, TIME};
use ctp_autodiff::trace::select_less;
use ctp_autodiff::{Out, Scalar};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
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

// ---------------------------------------------------------------------------
// Syntax tree

/// A binary operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `^` (or `**`)
    Pow,
}

impl BinOp {
    fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Pow => "^",
        }
    }
    fn prec(self) -> u8 {
        match self {
            BinOp::Add | BinOp::Sub => 1,
            BinOp::Mul | BinOp::Div => 2,
            BinOp::Pow => 4,
        }
    }
}

/// A parsed expression, before its symbols are resolved. Built by
/// [`parse`] or in code (the Python module builds one per operator);
/// `Display` renders text that parses back to the same tree (numbers
/// exactly, with the fewest parentheses).
#[derive(Clone, Debug, PartialEq)]
pub struct Ast {
    /// The node.
    pub node: AstNode,
    /// Byte range in the source text (`0..0` for trees built in code).
    pub span: Range<usize>,
}

/// A node of an [`Ast`].
#[derive(Clone, Debug, PartialEq)]
pub enum AstNode {
    /// A number.
    Num(f64),
    /// A symbol (`v`, `a.x`, a constant).
    Sym(String),
    /// Unary minus.
    Neg(Box<Ast>),
    /// A binary operation.
    Bin(BinOp, Box<Ast>, Box<Ast>),
    /// A function call.
    Call(String, Vec<Ast>),
}

impl Ast {
    /// A node without a source position.
    pub fn new(node: AstNode) -> Self {
        Self { node, span: 0..0 }
    }
    /// A number.
    pub fn num(v: f64) -> Self {
        Self::new(AstNode::Num(v))
    }
    /// A symbol.
    pub fn sym(name: impl Into<String>) -> Self {
        Self::new(AstNode::Sym(name.into()))
    }
    /// `-self`.
    pub fn negated(self) -> Self {
        Self::new(AstNode::Neg(Box::new(self)))
    }
    /// `self op rhs`.
    pub fn bin(self, op: BinOp, rhs: Ast) -> Self {
        Self::new(AstNode::Bin(op, Box::new(self), Box::new(rhs)))
    }
    /// `name(args)`.
    pub fn call(name: impl Into<String>, args: Vec<Ast>) -> Self {
        Self::new(AstNode::Call(name.into(), args))
    }
    /// The number, if the node is one.
    pub fn as_num(&self) -> Option<f64> {
        match self.node {
            AstNode::Num(v) => Some(v),
            _ => None,
        }
    }
    /// Precedence of the node as rendered: 1 `+ -`, 2 `* /`, 3 unary minus
    /// (and negative numbers), 4 `^`, 5 atoms.
    fn prec(&self) -> u8 {
        match &self.node {
            AstNode::Num(v) if v.is_sign_negative() => 3,
            AstNode::Num(_) | AstNode::Sym(_) | AstNode::Call(..) => 5,
            AstNode::Neg(_) => 3,
            AstNode::Bin(op, ..) => op.prec(),
        }
    }
    fn write_at(&self, f: &mut fmt::Formatter<'_>, min: u8) -> fmt::Result {
        if self.prec() < min {
            write!(f, "(")?;
            self.fmt_node(f)?;
            write!(f, ")")
        } else {
            self.fmt_node(f)
        }
    }
    fn fmt_node(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.node {
            AstNode::Num(v) => write!(f, "{}", fmt_num(*v)),
            AstNode::Sym(s) => write!(f, "{s}"),
            AstNode::Neg(x) => {
                write!(f, "-")?;
                x.write_at(f, 4)
            }
            AstNode::Bin(op, l, r) => {
                let (lmin, rmin) = match op {
                    BinOp::Add | BinOp::Sub => (1, 2),
                    BinOp::Mul | BinOp::Div => (2, 3),
                    BinOp::Pow => (5, 3),
                };
                l.write_at(f, lmin)?;
                match op {
                    BinOp::Add | BinOp::Sub => write!(f, " {} ", op.symbol())?,
                    _ => write!(f, "{}", op.symbol())?,
                }
                r.write_at(f, rmin)
            }
            AstNode::Call(name, args) => {
                write!(f, "{name}(")?;
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    a.write_at(f, 0)?;
                }
                write!(f, ")")
            }
        }
    }
}

/// Shortest text that reads back as exactly `v` (`150`, `0.02`, `1e-9`).
fn fmt_num(v: f64) -> String {
    let s = format!("{v:?}");
    match s.strip_suffix(".0") {
        Some(t) => t.to_string(),
        None => s,
    }
}

impl fmt::Display for Ast {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_at(f, 0)
    }
}

// ---------------------------------------------------------------------------
// Parser

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f64),
    Ident(String),
    Op(u8), // + - * / ^
    LParen,
    RParen,
    Comma,
    End,
}

#[derive(Clone, Debug)]
struct Token {
    tok: Tok,
    span: Range<usize>,
}

fn syntax(span: Range<usize>, m: impl Into<String>) -> ExprError {
    ExprError::at(span, ExprErrorKind::Syntax(m.into()))
}

fn lex(src: &str) -> Result<Vec<Token>, ExprError> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let start = i;
        if c.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        let tok =
            if c.is_ascii_digit() || (c == b'.' && b.get(i + 1).is_some_and(u8::is_ascii_digit)) {
                while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                    i += 1;
                }
                if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                    let mut k = i + 1;
                    if k < b.len() && (b[k] == b'+' || b[k] == b'-') {
                        k += 1;
                    }
                    if k < b.len() && b[k].is_ascii_digit() {
                        while k < b.len() && b[k].is_ascii_digit() {
                            k += 1;
                        }
                        i = k;
                    }
                }
                let text = &src[start..i];
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() => Tok::Num(v),
                    _ => return Err(syntax(start..i, format!("invalid number '{text}'"))),
                }
            } else if c.is_ascii_alphabetic() || c == b'_' {
                let ident_end = |mut k: usize| {
                    while k < b.len() && (b[k].is_ascii_alphanumeric() || b[k] == b'_') {
                        k += 1;
                    }
                    k
                };
                i = ident_end(i);
                // `a.x`: one dotted component
                if i + 1 < b.len()
                    && b[i] == b'.'
                    && (b[i + 1].is_ascii_alphabetic() || b[i + 1] == b'_')
                {
                    i = ident_end(i + 1);
                }
                Tok::Ident(src[start..i].to_string())
            } else {
                i += 1;
                match c {
                    b'+' | b'-' | b'/' | b'^' => Tok::Op(c),
                    b'*' if b.get(i) == Some(&b'*') => {
                        i += 1;
                        Tok::Op(b'^')
                    }
                    b'*' => Tok::Op(b'*'),
                    b'(' => Tok::LParen,
                    b')' => Tok::RParen,
                    b',' => Tok::Comma,
                    _ => {
                        let ch = src[start..].chars().next().unwrap_or('?');
                        let end = start + ch.len_utf8();
                        return Err(syntax(start..end, format!("unexpected character '{ch}'")));
                    }
                }
            };
        out.push(Token {
            tok,
            span: start..i,
        });
    }
    out.push(Token {
        tok: Tok::End,
        span: b.len()..b.len(),
    });
    Ok(out)
}

/// Deepest nesting of parentheses and unary operators accepted.
const MAX_DEPTH: usize = 200;

struct Parser<'a> {
    src: &'a str,
    toks: Vec<Token>,
    pos: usize,
    depth: usize,
}

impl Parser<'_> {
    fn peek(&self) -> &Token {
        &self.toks[self.pos]
    }
    fn next(&mut self) -> Token {
        let t = self.toks[self.pos].clone();
        if self.pos + 1 < self.toks.len() {
            self.pos += 1;
        }
        t
    }
    fn describe(&self, t: &Token) -> String {
        match t.tok {
            Tok::End => "end of expression".into(),
            _ => format!("'{}'", &self.src[t.span.clone()]),
        }
    }
    fn unexpected(&self, t: &Token, wanted: &str) -> ExprError {
        syntax(
            t.span.clone(),
            format!("expected {wanted}, found {}", self.describe(t)),
        )
    }
    fn enter(&mut self, span: Range<usize>) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(syntax(
                span,
                format!("expression nested deeper than {MAX_DEPTH} levels"),
            ));
        }
        Ok(())
    }
    fn binary(op: BinOp, l: Ast, r: Ast) -> Ast {
        let span = l.span.start..r.span.end;
        Ast {
            node: AstNode::Bin(op, Box::new(l), Box::new(r)),
            span,
        }
    }
    fn expr(&mut self) -> Result<Ast, ExprError> {
        let mut l = self.term()?;
        loop {
            let op = match self.peek().tok {
                Tok::Op(b'+') => BinOp::Add,
                Tok::Op(b'-') => BinOp::Sub,
                _ => return Ok(l),
            };
            self.next();
            let r = self.term()?;
            l = Self::binary(op, l, r);
        }
    }
    fn term(&mut self) -> Result<Ast, ExprError> {
        let mut l = self.unary()?;
        loop {
            let op = match self.peek().tok {
                Tok::Op(b'*') => BinOp::Mul,
                Tok::Op(b'/') => BinOp::Div,
                _ => return Ok(l),
            };
            self.next();
            let r = self.unary()?;
            l = Self::binary(op, l, r);
        }
    }
    fn unary(&mut self) -> Result<Ast, ExprError> {
        let t = self.peek().clone();
        match t.tok {
            Tok::Op(b'-') | Tok::Op(b'+') => {
                self.enter(t.span.clone())?;
                self.next();
                let x = self.unary()?;
                self.depth -= 1;
                if t.tok == Tok::Op(b'+') {
                    return Ok(x);
                }
                let span = t.span.start..x.span.end;
                Ok(Ast {
                    node: AstNode::Neg(Box::new(x)),
                    span,
                })
            }
            _ => self.power(),
        }
    }
    fn power(&mut self) -> Result<Ast, ExprError> {
        let base = self.atom()?;
        if self.peek().tok == Tok::Op(b'^') {
            let t = self.next();
            self.enter(t.span)?;
            let e = self.unary()?;
            self.depth -= 1;
            return Ok(Self::binary(BinOp::Pow, base, e));
        }
        Ok(base)
    }
    fn atom(&mut self) -> Result<Ast, ExprError> {
        let t = self.next();
        match t.tok {
            Tok::Num(v) => Ok(Ast {
                node: AstNode::Num(v),
                span: t.span,
            }),
            Tok::Ident(name) => {
                if self.peek().tok != Tok::LParen {
                    return Ok(Ast {
                        node: AstNode::Sym(name),
                        span: t.span,
                    });
                }
                self.enter(t.span.clone())?;
                self.next();
                let mut args = Vec::new();
                if self.peek().tok != Tok::RParen {
                    loop {
                        args.push(self.expr()?);
                        let s = self.next();
                        match s.tok {
                            Tok::Comma => continue,
                            Tok::RParen => break,
                            _ => return Err(self.unexpected(&s, "',' or ')'")),
                        }
                    }
                } else {
                    self.next();
                }
                self.depth -= 1;
                let end = self.toks[self.pos - 1].span.end;
                Ok(Ast {
                    node: AstNode::Call(name, args),
                    span: t.span.start..end,
                })
            }
            Tok::LParen => {
                self.enter(t.span.clone())?;
                let mut x = self.expr()?;
                let close = self.next();
                if close.tok != Tok::RParen {
                    return Err(self.unexpected(&close, "')'"));
                }
                self.depth -= 1;
                x.span = t.span.start..close.span.end;
                Ok(x)
            }
            _ => Err(self.unexpected(&t, "a number, a symbol, a function or '('")),
        }
    }
}

/// Longest expression text accepted, bytes.
pub const MAX_LEN: usize = 100_000;
/// Most tokens (numbers, symbols, operators, functions, parentheses) in an
/// expression: every tree node comes from one, so this bounds the node
/// count, and with it the depth of the compile, evaluation, printing and
/// drop of the tree (a flat sum is a chain as long as the sum). A chain of
/// 3000 additions compiles and evaluates on a 2 MiB thread stack (the
/// default of a spawned Rust thread), 4000 do not; the limit keeps the
/// deepest tree at half of what was measured to work.
pub const MAX_TOKENS: usize = 2_000;

/// Parse expression text into a tree (no symbol is resolved yet). Text
/// longer than [`MAX_LEN`] bytes or of more than [`MAX_TOKENS`] tokens is
/// refused, saying so.
pub fn parse(src: &str) -> Result<Ast, ExprError> {
    if src.len() > MAX_LEN {
        return Err(syntax(
            0..0,
            format!(
                "expression of {} bytes: the limit is {MAX_LEN} (split the term, or write it in Rust as a declared term)",
                src.len()
            ),
        ));
    }
    let toks = lex(src)?;
    if toks.len() > MAX_TOKENS + 1 {
        return Err(syntax(
            0..0,
            format!(
                "expression of {} tokens: the limit is {MAX_TOKENS} (split the term, or write it in Rust as a declared term)",
                toks.len() - 1
            ),
        ));
    }
    let mut p = Parser {
        src,
        toks,
        pos: 0,
        depth: 0,
    };
    if p.peek().tok == Tok::End {
        return Err(syntax(0..src.len(), "empty expression"));
    }
    let ast = p.expr()?;
    let t = p.peek().clone();
    if t.tok != Tok::End {
        return Err(syntax(
            t.span.clone(),
            format!("unexpected {} after a complete expression", p.describe(&t)),
        ));
    }
    Ok(ast)
}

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

#[derive(Clone, Debug)]
enum Node {
    Const(f64),
    Var(Who, Field),
    Neg(Box<Node>),
    Add(Box<Node>, Box<Node>),
    Sub(Box<Node>, Box<Node>),
    Mul(Box<Node>, Box<Node>),
    Div(Box<Node>, Box<Node>),
    /// `x + c` (and `c + x`).
    AddC(Box<Node>, f64),
    /// `x - c`.
    SubC(Box<Node>, f64),
    /// `c - x`, evaluated `-x + c`.
    CSub(f64, Box<Node>),
    /// `x * c` (and `c * x`).
    MulC(Box<Node>, f64),
    /// `x / c`.
    DivC(Box<Node>, f64),
    /// `c / x`, evaluated `recip(x) * c`.
    CDiv(f64, Box<Node>),
    Powi(Box<Node>, i32),
    Powf(Box<Node>, f64),
    Pow(Box<Node>, Box<Node>),
    F1(F1, Box<Node>),
    F2(F2, Box<Node>, Box<Node>),
}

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

impl Node {
    fn eval<S: Scalar, E: Env<S>>(&self, e: &E) -> S {
        match self {
            Node::Const(c) => S::from(*c),
            Node::Var(w, f) => e.get(*w, *f),
            Node::Neg(a) => -a.eval(e),
            Node::Add(a, b) => a.eval(e) + b.eval(e),
            Node::Sub(a, b) => a.eval(e) - b.eval(e),
            Node::Mul(a, b) => a.eval(e) * b.eval(e),
            Node::Div(a, b) => a.eval(e) / b.eval(e),
            Node::AddC(a, c) => a.eval(e) + *c,
            Node::SubC(a, c) => a.eval(e) - *c,
            Node::CSub(c, a) => -a.eval(e) + *c,
            Node::MulC(a, c) => a.eval(e) * *c,
            Node::DivC(a, c) => a.eval(e) / *c,
            Node::CDiv(c, a) => a.eval(e).recip() * *c,
            Node::Powi(a, n) => a.eval(e).powi(*n),
            Node::Powf(a, p) => a.eval(e).powf(*p),
            Node::Pow(a, b) => a.eval(e).powd(b.eval(e)),
            Node::F1(f, a) => f1(*f, a.eval(e)),
            Node::F2(f, a, b) => f2(*f, a.eval(e), b.eval(e)),
        }
    }
    fn fields(&self, out: &mut Vec<(Who, Field)>) {
        match self {
            Node::Const(_) => {}
            Node::Var(w, f) => {
                if !out.contains(&(*w, *f)) {
                    out.push((*w, *f));
                }
            }
            Node::Neg(a)
            | Node::AddC(a, _)
            | Node::SubC(a, _)
            | Node::CSub(_, a)
            | Node::MulC(a, _)
            | Node::DivC(a, _)
            | Node::CDiv(_, a)
            | Node::Powi(a, _)
            | Node::Powf(a, _)
            | Node::F1(_, a) => a.fields(out),
            Node::Add(a, b)
            | Node::Sub(a, b)
            | Node::Mul(a, b)
            | Node::Div(a, b)
            | Node::Pow(a, b)
            | Node::F2(_, a, b) => {
                a.fields(out);
                b.fields(out);
            }
        }
    }
}

/// The context an expression is compiled in.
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

fn compile(ast: &Ast, cx: &Context<'_>) -> Result<Node, ExprError> {
    use Node::*;
    Ok(match &ast.node {
        AstNode::Num(v) => Const(*v),
        AstNode::Sym(name) => {
            if let Some((w, f)) = cx.state(name) {
                Var(w, f)
            } else if let Some(c) = cx.constant(name) {
                Const(c)
            } else {
                return Err(ExprError::at(
                    ast.span.clone(),
                    ExprErrorKind::UnknownSymbol {
                        name: name.clone(),
                        known: cx.symbol_names(),
                    },
                ));
            }
        }
        AstNode::Neg(x) => match compile(x, cx)? {
            Const(c) => Const(-c),
            n => Neg(Box::new(n)),
        },
        AstNode::Bin(op, l, r) => {
            let (l, r) = (compile(l, cx)?, compile(r, cx)?);
            match (op, l, r) {
                (op, Const(a), Const(b)) => Const(match op {
                    BinOp::Add => a + b,
                    BinOp::Sub => a - b,
                    BinOp::Mul => a * b,
                    BinOp::Div => a / b,
                    BinOp::Pow => pow_f64(a, b),
                }),
                (BinOp::Add, x, Const(c)) | (BinOp::Add, Const(c), x) => AddC(Box::new(x), c),
                (BinOp::Sub, x, Const(c)) => SubC(Box::new(x), c),
                (BinOp::Sub, Const(c), x) => CSub(c, Box::new(x)),
                (BinOp::Mul, x, Const(c)) | (BinOp::Mul, Const(c), x) => MulC(Box::new(x), c),
                (BinOp::Div, x, Const(c)) => DivC(Box::new(x), c),
                (BinOp::Div, Const(c), x) => CDiv(c, Box::new(x)),
                // n_h^2 = A^2 + B^2: smooth at zero g, where n_h is not
                (BinOp::Pow, Var(w, Field::Nh), Const(2.0)) => Add(
                    Box::new(Mul(
                        Box::new(Var(w, Field::BankA)),
                        Box::new(Var(w, Field::BankA)),
                    )),
                    Box::new(Mul(
                        Box::new(Var(w, Field::BankB)),
                        Box::new(Var(w, Field::BankB)),
                    )),
                ),
                (BinOp::Pow, x, Const(c)) => match as_powi(c) {
                    Some(n) => Powi(Box::new(x), n),
                    None => Powf(Box::new(x), c),
                },
                (BinOp::Add, a, b) => Add(Box::new(a), Box::new(b)),
                (BinOp::Sub, a, b) => Sub(Box::new(a), Box::new(b)),
                (BinOp::Mul, a, b) => Mul(Box::new(a), Box::new(b)),
                (BinOp::Div, a, b) => Div(Box::new(a), Box::new(b)),
                (BinOp::Pow, a, b) => Pow(Box::new(a), Box::new(b)),
            }
        }
        AstNode::Call(name, args) => {
            let arity = |expected: usize| {
                if args.len() == expected {
                    Ok(())
                } else {
                    Err(ExprError::at(
                        ast.span.clone(),
                        ExprErrorKind::Arity {
                            function: name.clone(),
                            expected,
                            got: args.len(),
                        },
                    ))
                }
            };
            if let Some(&(_, f)) = FUNCTIONS1.iter().find(|(n, _)| n == name) {
                arity(1)?;
                match compile(&args[0], cx)? {
                    Const(c) => Const(f1(f, c)),
                    x => F1(f, Box::new(x)),
                }
            } else if let Some(&(_, f)) = FUNCTIONS2.iter().find(|(n, _)| n == name) {
                arity(2)?;
                match (compile(&args[0], cx)?, compile(&args[1], cx)?) {
                    (Const(a), Const(b)) => Const(f2(f, a, b)),
                    (a, b) => F2(f, Box::new(a), Box::new(b)),
                }
            } else {
                let end = ast.span.start + name.len();
                let span = if ast.span.end >= end {
                    ast.span.start..end
                } else {
                    ast.span.clone()
                };
                return Err(ExprError::at(
                    span,
                    ExprErrorKind::UnknownFunction {
                        name: name.clone(),
                        known: function_names().into_iter().map(String::from).collect(),
                    },
                ));
            }
        }
    })
}

/// An integer exponent small enough for `powi`.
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
    root: Node,
    fields: Vec<(Who, Field)>,
    pair: bool,
}

impl Expr {
    /// Parse and compile `text` in the context `cx`.
    pub fn new(text: &str, cx: &Context<'_>) -> Result<Self, ExprError> {
        let ast = parse(text)?;
        let root = compile(&ast, cx)?;
        let mut fields = Vec::new();
        root.fields(&mut fields);
        Ok(Self {
            text: text.to_string(),
            root,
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
    /// The value at one aircraft's state (a vehicle expression).
    #[inline]
    pub fn eval<S: Scalar>(&self, s: &VehicleAt<S>) -> S {
        self.root.eval(s)
    }
    /// The value at two aircraft's states (a pairwise expression).
    #[inline]
    pub fn eval_pair<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>) -> S {
        self.root.eval(&PairEnv(a, b))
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

// ---------------------------------------------------------------------------
// Term specifications (the scenario file's `terms`)

/// Where an expression term holds, or what it costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TermKind {
    /// At every time (collocation points, refinement points, 20x grid).
    Path,
    /// At tau = 0.
    Initial,
    /// At tau = 1.
    Terminal,
    /// `weight * integral_0^1 expr dtau` (the mean over the mission).
    RunningCost,
    /// `weight * expr` at tau = 1.
    TerminalCost,
    /// `weight * expr(T)`: reads the duration `T` only.
    DurationCost,
    /// Between every pair of aircraft at common true times.
    Pairwise,
}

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
    /// A cost (weight, no bounds).
    pub fn is_cost(self) -> bool {
        matches!(
            self,
            TermKind::RunningCost | TermKind::TerminalCost | TermKind::DurationCost
        )
    }
    /// Name in files.
    pub fn name(self) -> &'static str {
        match self {
            TermKind::Path => "path",
            TermKind::Initial => "initial",
            TermKind::Terminal => "terminal",
            TermKind::RunningCost => "running_cost",
            TermKind::TerminalCost => "terminal_cost",
            TermKind::DurationCost => "duration_cost",
            TermKind::Pairwise => "pairwise",
        }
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

/// One user term of a scenario file (`terms[]`, `scenarios/README.md`,
/// "Expression terms").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermSpec {
    /// Term name (row names `{vehicle}.{name}[{where}]`).
    pub name: String,
    /// Where it holds or what it costs.
    pub kind: TermKind,
    /// The expression (SI units).
    pub expr: String,
    /// Lower bound of a constraint, in `units`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    /// Upper bound of a constraint, in `units`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
    /// Units of a constraint's value and bounds (one of [`UNITS`]); they
    /// set the row's scale.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub units: String,
    /// Weight of a cost (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
    /// The vehicles it applies to (default: every vehicle; a pairwise term
    /// applies to pairs of two listed vehicles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicles: Option<Vec<String>>,
    /// Named constants of the expression.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub constants: BTreeMap<String, f64>,
}

impl TermSpec {
    /// A path constraint `lower <= expr <= upper` (in `units`).
    pub fn path(
        name: &str,
        expr: &str,
        lower: Option<f64>,
        upper: Option<f64>,
        units: &str,
    ) -> Self {
        Self {
            name: name.into(),
            kind: TermKind::Path,
            expr: expr.into(),
            lower,
            upper,
            units: units.into(),
            weight: None,
            vehicles: None,
            constants: BTreeMap::new(),
        }
    }
    /// A cost of kind `kind` with weight `weight`.
    pub fn cost(name: &str, kind: TermKind, expr: &str, weight: f64) -> Self {
        Self {
            name: name.into(),
            kind,
            expr: expr.into(),
            lower: None,
            upper: None,
            units: String::new(),
            weight: Some(weight),
            vehicles: None,
            constants: BTreeMap::new(),
        }
    }
}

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
    let cx = Context {
        pair: spec.kind == TermKind::Pairwise,
        constants: &spec.constants,
        g,
    };
    let expr = Expr::new(&spec.expr, &cx).map_err(|e| e.named(name))?;
    if let (Node::Const(c), true) = (&expr.root, expr.fields.is_empty()) {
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
    let row = if spec.kind.is_cost() {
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
        Row::cost(name)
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
        Row::between(name, lo, hi).scale(scale).unit(unit)
    };
    let weight = match spec.weight {
        Some(w) if !w.is_finite() => return Err(bad(format!("weight: {w} is not finite"))),
        Some(w) => w,
        None => 1.0,
    };
    let applies = match &spec.vehicles {
        None => None,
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
            Some(on)
        }
    };
    Ok(Compiled {
        name: name.to_string(),
        kind: spec.kind,
        expr,
        row,
        weight,
        vehicles: applies,
    })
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
