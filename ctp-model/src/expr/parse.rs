//! The syntax of the expression language: the tree ([`Ast`]), its text
//! (`Display`), the lexer and the recursive-descent parser ([`parse`]),
//! and the stated limits of an expression.
//!
//! A chain of one precedence level (`a + b - c ...`, `a*b/c ...`) is one
//! n-ary node ([`AstNode::Sum`], [`AstNode::Prod`]) however long, so the
//! depth of a tree is bounded by the nesting of its text (parentheses,
//! unary minus, `^`, calls: at most [`MAX_DEPTH`]), not by its size.
//! Printing and dropping a tree use explicit stacks, so they hold on any
//! tree, including deep ones built in code.

use super::{syntax, ExprError, ExprErrorKind};
use std::fmt;
use std::ops::Range;

// ---------------------------------------------------------------------------
// Limits

/// Longest expression text accepted, bytes (1 MB: a flat sum of about
/// 100 000 products such as `2.5*v`).
pub const MAX_LEN: usize = 1_000_000;
/// Most nodes of an expression's tree: numbers, symbols, calls, and one
/// per operator (`a + b + c` counts five). The compiled tape has about as
/// many operations.
pub const MAX_NODES: usize = 500_000;
/// Deepest nesting of parentheses, unary operators, `^` and function
/// calls accepted.
pub const MAX_DEPTH: usize = 200;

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
    /// The operator as printed between its operands.
    fn text(self) -> &'static str {
        match self {
            BinOp::Add => " + ",
            BinOp::Sub => " - ",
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
    /// Least precedence of the (left, right) operands printed without
    /// parentheses.
    fn operand_prec(self) -> (u8, u8) {
        match self {
            BinOp::Add | BinOp::Sub => (1, 2),
            BinOp::Mul | BinOp::Div => (2, 3),
            BinOp::Pow => (5, 3),
        }
    }
}

/// A parsed expression, before its symbols are resolved. Built by
/// [`parse`] or in code (the Python module builds one per operator with
/// [`Ast::bin`]); `Display` renders text that parses back to the same tree
/// (numbers exactly, with the fewest parentheses).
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
    /// A sum `t0 + t1 - t2 ...`, evaluated left to right: the first term,
    /// then each further term with its operator ([`BinOp::Add`] or
    /// [`BinOp::Sub`]). The parser makes one for every chain of `+ -`.
    Sum(Box<Ast>, Vec<(BinOp, Ast)>),
    /// A product `t0 * t1 / t2 ...`, left to right ([`BinOp::Mul`] or
    /// [`BinOp::Div`]).
    Prod(Box<Ast>, Vec<(BinOp, Ast)>),
    /// A binary operation: `^` (the parser makes `Sum`/`Prod` for the
    /// others; a `Bin` of `+ - * /` built in code means the same).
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
    /// `self op rhs`. `+ -` extend a [`AstNode::Sum`] that `self` is (as
    /// `(a + b) + c` is `a + b + c`), `* /` a [`AstNode::Prod`]; `rhs` stays
    /// one operand (`a + (b + c)` keeps its order of evaluation).
    pub fn bin(mut self, op: BinOp, rhs: Ast) -> Self {
        let end = rhs.span.end.max(self.span.end);
        let sum = matches!(op, BinOp::Add | BinOp::Sub);
        match &mut self.node {
            AstNode::Sum(_, rest) if sum => rest.push((op, rhs)),
            AstNode::Prod(_, rest) if op == BinOp::Mul || op == BinOp::Div => rest.push((op, rhs)),
            _ => {
                let span = self.span.start..end;
                let first = Box::new(self);
                let node = match op {
                    BinOp::Pow => AstNode::Bin(op, first, Box::new(rhs)),
                    _ if sum => AstNode::Sum(first, vec![(op, rhs)]),
                    _ => AstNode::Prod(first, vec![(op, rhs)]),
                };
                return Ast { node, span };
            }
        }
        self.span.end = end;
        self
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
            AstNode::Sum(..) => 1,
            AstNode::Prod(..) => 2,
            AstNode::Bin(op, ..) => op.prec(),
        }
    }
    /// Move the children out of `node` onto `stack` (leaving leaves), for
    /// the iterative drop.
    fn take_children(node: &mut AstNode, stack: &mut Vec<Ast>) {
        let take = |b: &mut Box<Ast>| std::mem::replace(&mut **b, Ast::num(0.0));
        match node {
            AstNode::Num(_) | AstNode::Sym(_) => {}
            AstNode::Neg(x) => stack.push(take(x)),
            AstNode::Sum(first, rest) | AstNode::Prod(first, rest) => {
                stack.push(take(first));
                stack.extend(rest.drain(..).map(|(_, t)| t));
            }
            AstNode::Bin(_, l, r) => {
                stack.push(take(l));
                stack.push(take(r));
            }
            AstNode::Call(_, args) => stack.append(args),
        }
    }
}

impl Drop for Ast {
    /// Iterative: a tree of any depth drops without deep recursion (each
    /// node is emptied of its children before it is dropped).
    fn drop(&mut self) {
        let mut stack = Vec::new();
        Self::take_children(&mut self.node, &mut stack);
        while let Some(mut a) = stack.pop() {
            Self::take_children(&mut a.node, &mut stack);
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

/// A piece of the text still to print.
enum Piece<'a> {
    /// A tree, in parentheses if its precedence is below the number.
    At(&'a Ast, u8),
    /// Literal text.
    Text(&'a str),
}

impl fmt::Display for Ast {
    /// Iterative (an explicit stack of pieces), for trees of any depth.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut stack = vec![Piece::At(self, 0)];
        while let Some(p) = stack.pop() {
            let (a, min) = match p {
                Piece::Text(s) => {
                    f.write_str(s)?;
                    continue;
                }
                Piece::At(a, min) => (a, min),
            };
            if a.prec() < min {
                f.write_str("(")?;
                stack.push(Piece::Text(")"));
            }
            match &a.node {
                AstNode::Num(v) => f.write_str(&fmt_num(*v))?,
                AstNode::Sym(s) => f.write_str(s)?,
                AstNode::Neg(x) => {
                    f.write_str("-")?;
                    stack.push(Piece::At(x, 4));
                }
                AstNode::Sum(first, rest) | AstNode::Prod(first, rest) => {
                    let (lmin, rmin) = match a.node {
                        AstNode::Sum(..) => BinOp::Add.operand_prec(),
                        _ => BinOp::Mul.operand_prec(),
                    };
                    for (op, t) in rest.iter().rev() {
                        stack.push(Piece::At(t, rmin));
                        stack.push(Piece::Text(op.text()));
                    }
                    stack.push(Piece::At(first, lmin));
                }
                AstNode::Bin(op, l, r) => {
                    let (lmin, rmin) = op.operand_prec();
                    stack.push(Piece::At(r, rmin));
                    stack.push(Piece::Text(op.text()));
                    stack.push(Piece::At(l, lmin));
                }
                AstNode::Call(name, args) => {
                    f.write_str(name)?;
                    f.write_str("(")?;
                    stack.push(Piece::Text(")"));
                    for (i, x) in args.iter().enumerate().rev() {
                        stack.push(Piece::At(x, 0));
                        if i > 0 {
                            stack.push(Piece::Text(", "));
                        }
                    }
                }
            }
        }
        Ok(())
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

struct Parser<'a> {
    src: &'a str,
    toks: Vec<Token>,
    pos: usize,
    depth: usize,
    nodes: usize,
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
                format!("expression nested deeper than {MAX_DEPTH} levels (parentheses, unary operators, '^', calls): the limit is {MAX_DEPTH}"),
            ));
        }
        Ok(())
    }
    /// Count one node of the tree.
    fn node(&mut self, span: &Range<usize>) -> Result<(), ExprError> {
        self.nodes += 1;
        if self.nodes > MAX_NODES {
            return Err(syntax(
                span.clone(),
                format!("expression of more than {MAX_NODES} nodes (numbers, symbols, operators, calls): the limit is {MAX_NODES} {SPLIT}"),
            ));
        }
        Ok(())
    }
    /// A chain of one precedence level: `+ -` (`sum`) or `* /`.
    fn chain(&mut self, sum: bool) -> Result<Ast, ExprError> {
        let operand = |p: &mut Self| if sum { p.term() } else { p.unary() };
        let first = operand(self)?;
        let mut rest = Vec::new();
        loop {
            let op = match (sum, &self.peek().tok) {
                (true, Tok::Op(b'+')) => BinOp::Add,
                (true, Tok::Op(b'-')) => BinOp::Sub,
                (false, Tok::Op(b'*')) => BinOp::Mul,
                (false, Tok::Op(b'/')) => BinOp::Div,
                _ => break,
            };
            let t = self.next();
            self.node(&t.span)?;
            rest.push((op, operand(self)?));
        }
        let Some(end) = rest.last().map(|(_, t): &(BinOp, Ast)| t.span.end) else {
            return Ok(first);
        };
        let span = first.span.start..end;
        // `(a - b) - c` is `a - b - c`: one chain, evaluated in the same order
        let mut first = first;
        let same = matches!(
            (&first.node, sum),
            (AstNode::Sum(..), true) | (AstNode::Prod(..), false)
        );
        if same {
            if let AstNode::Sum(_, more) | AstNode::Prod(_, more) = &mut first.node {
                more.extend(rest);
            }
            first.span = span;
            return Ok(first);
        }
        let first = Box::new(first);
        let node = if sum {
            AstNode::Sum(first, rest)
        } else {
            AstNode::Prod(first, rest)
        };
        Ok(Ast { node, span })
    }
    fn expr(&mut self) -> Result<Ast, ExprError> {
        self.chain(true)
    }
    fn term(&mut self) -> Result<Ast, ExprError> {
        self.chain(false)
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
                self.node(&t.span)?;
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
            self.enter(t.span.clone())?;
            self.node(&t.span)?;
            let e = self.unary()?;
            self.depth -= 1;
            let span = base.span.start..e.span.end;
            return Ok(Ast {
                node: AstNode::Bin(BinOp::Pow, Box::new(base), Box::new(e)),
                span,
            });
        }
        Ok(base)
    }
    fn atom(&mut self) -> Result<Ast, ExprError> {
        let t = self.next();
        if matches!(t.tok, Tok::Num(_) | Tok::Ident(_)) {
            self.node(&t.span)?;
        }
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

/// What an error about the size of an expression suggests.
const SPLIT: &str = "(split the term, or write it in Rust as a declared term)";

/// Parse expression text into a tree (no symbol is resolved yet). Text
/// longer than [`MAX_LEN`] bytes, of more than [`MAX_NODES`] nodes or
/// nested deeper than [`MAX_DEPTH`] is refused, saying which limit.
pub fn parse(src: &str) -> Result<Ast, ExprError> {
    if src.len() > MAX_LEN {
        let m = format!(
            "expression of {} bytes: the limit is {MAX_LEN} bytes {SPLIT}",
            src.len()
        );
        return Err(ExprError::spec("", ExprErrorKind::Syntax(m)));
    }
    let toks = lex(src)?;
    let mut p = Parser {
        src,
        toks,
        pos: 0,
        depth: 0,
        nodes: 0,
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
