//! Terms without Rust, from Python: symbolic expressions over one
//! aircraft's state (`ctp.state()`) or two (`ctp.pair()`), with operator
//! overloading, rendered to the expression text of a scenario file's
//! `terms` (`ctp_model::expr`). Nothing of Python runs during a solve: a
//! term is text in the scenario, compiled once in Rust.

use crate::py::PyScenario;
use ctp_pipeline::model::expr::{
    function_names, parse, Ast, BinOp, TermKind, TermSpec, PAIR_SYMBOLS, VEHICLE_SYMBOLS,
};
use pyo3::exceptions::{PyAttributeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::pyclass::CompareOp;
use std::collections::BTreeMap;

/// A symbolic expression over the state of one aircraft (`ctp.state()`) or
/// two (`ctp.pair()`). Combine with numbers and other expressions using
/// `+ - * / **`, unary `-`, `abs()` and the functions `ctp.sqrt`, `ctp.exp`,
/// `ctp.log`, `ctp.sin`, `ctp.cos`, `ctp.tan`, `ctp.atan2`, `ctp.min`,
/// `ctp.max`, ...; compare with `>=`, `<=`, `==` to get a `Constraint`.
/// `str(e)` is the expression text a scenario file takes.
#[pyclass(name = "Expr", module = "ctp", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyExpr {
    pub(crate) ast: Ast,
}

/// A number or an expression, as an operand.
#[derive(FromPyObject)]
pub enum Operand {
    Expr(PyExpr),
    Num(f64),
}

fn number(v: f64) -> PyResult<Ast> {
    if v.is_finite() {
        Ok(Ast::num(v))
    } else {
        Err(PyValueError::new_err(format!(
            "{v} is not a finite number: expressions hold finite constants only"
        )))
    }
}

impl Operand {
    fn ast(self) -> PyResult<Ast> {
        match self {
            Operand::Expr(e) => Ok(e.ast),
            Operand::Num(v) => number(v),
        }
    }
}

fn bin(l: Ast, op: BinOp, r: Ast) -> PyExpr {
    PyExpr { ast: l.bin(op, r) }
}

/// `lhs >= rhs` etc. as `lower <= expr <= upper`: a number on either side
/// becomes the bound; two expressions give `lhs - rhs` against 0.
fn compare(lhs: Ast, rhs: Ast, op: CompareOp) -> PyResult<PyConstraint> {
    let (expr, bound) = match rhs.as_num() {
        Some(c) => (lhs, c),
        None => (lhs.bin(BinOp::Sub, rhs), 0.0),
    };
    let (lower, upper) = match op {
        CompareOp::Ge | CompareOp::Gt => (Some(bound), None),
        CompareOp::Le | CompareOp::Lt => (None, Some(bound)),
        CompareOp::Eq => (Some(bound), Some(bound)),
        CompareOp::Ne => {
            return Err(PyTypeError::new_err(
                "'!=' is not a constraint; use >=, <= or ==",
            ))
        }
    };
    Ok(PyConstraint { expr, lower, upper })
}

#[pymethods]
impl PyExpr {
    /// numpy defers to the operators of `Expr` (`np.float64(2) * s.v`).
    #[classattr]
    fn __array_ufunc__() -> Option<bool> {
        None
    }
    /// Parse expression text (checked for syntax only; symbols are checked
    /// when the term is added to a scenario).
    #[new]
    fn new(text: &str) -> PyResult<Self> {
        parse(text)
            .map(|ast| Self { ast })
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }
    fn __add__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(self.ast.clone(), BinOp::Add, o.ast()?))
    }
    fn __radd__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(o.ast()?, BinOp::Add, self.ast.clone()))
    }
    fn __sub__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(self.ast.clone(), BinOp::Sub, o.ast()?))
    }
    fn __rsub__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(o.ast()?, BinOp::Sub, self.ast.clone()))
    }
    fn __mul__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(self.ast.clone(), BinOp::Mul, o.ast()?))
    }
    fn __rmul__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(o.ast()?, BinOp::Mul, self.ast.clone()))
    }
    fn __truediv__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(self.ast.clone(), BinOp::Div, o.ast()?))
    }
    fn __rtruediv__(&self, o: Operand) -> PyResult<PyExpr> {
        Ok(bin(o.ast()?, BinOp::Div, self.ast.clone()))
    }
    fn __pow__(&self, o: Operand, modulo: Option<Py<PyAny>>) -> PyResult<PyExpr> {
        no_modulo(modulo)?;
        Ok(bin(self.ast.clone(), BinOp::Pow, o.ast()?))
    }
    fn __rpow__(&self, o: Operand, modulo: Option<Py<PyAny>>) -> PyResult<PyExpr> {
        no_modulo(modulo)?;
        Ok(bin(o.ast()?, BinOp::Pow, self.ast.clone()))
    }
    fn __neg__(&self) -> PyExpr {
        PyExpr {
            ast: self.ast.clone().negated(),
        }
    }
    fn __pos__(&self) -> PyExpr {
        self.clone()
    }
    fn __abs__(&self) -> PyExpr {
        PyExpr {
            ast: Ast::call("abs", vec![self.ast.clone()]),
        }
    }
    fn __richcmp__(&self, o: Operand, op: CompareOp) -> PyResult<PyConstraint> {
        compare(self.ast.clone(), o.ast()?, op)
    }
    fn __bool__(&self) -> PyResult<bool> {
        Err(PyTypeError::new_err(
            "an expression has no truth value (chained comparisons such as \
             `lo <= e <= hi` are not supported: use ctp.bounded(lo, e, hi))",
        ))
    }
    fn __str__(&self) -> String {
        self.ast.to_string()
    }
    fn __repr__(&self) -> String {
        format!("ctp.Expr({:?})", self.ast.to_string())
    }
}

fn no_modulo(m: Option<Py<PyAny>>) -> PyResult<()> {
    match m {
        None => Ok(()),
        Some(_) => Err(PyTypeError::new_err(
            "pow() with a modulus is not supported",
        )),
    }
}

/// `lower <= expr <= upper` (either bound may be None): what comparing an
/// `Expr` gives. Pass it to `Scenario.add_path_constraint` and friends.
#[pyclass(name = "Constraint", module = "ctp", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyConstraint {
    expr: Ast,
    lower: Option<f64>,
    upper: Option<f64>,
}

#[pymethods]
impl PyConstraint {
    /// The expression text.
    #[getter]
    fn expr(&self) -> String {
        self.expr.to_string()
    }
    /// Lower bound (None: unbounded below).
    #[getter]
    fn lower(&self) -> Option<f64> {
        self.lower
    }
    /// Upper bound (None: unbounded above).
    #[getter]
    fn upper(&self) -> Option<f64> {
        self.upper
    }
    fn __bool__(&self) -> PyResult<bool> {
        Err(PyTypeError::new_err(
            "a constraint has no truth value (chained comparisons such as \
             `lo <= e <= hi` are not supported: use ctp.bounded(lo, e, hi))",
        ))
    }
    fn __repr__(&self) -> String {
        let b = |v: Option<f64>| v.map_or("None".to_string(), |v| format!("{v:?}"));
        format!(
            "ctp.Constraint({:?}, lower={}, upper={})",
            self.expr.to_string(),
            b(self.lower),
            b(self.upper)
        )
    }
}

/// `lower <= expr <= upper` as one constraint (CasADi's `opti.bounded`).
#[pyfunction]
fn bounded(lower: Option<f64>, expr: Operand, upper: Option<f64>) -> PyResult<PyConstraint> {
    for v in [lower, upper].into_iter().flatten() {
        number(v)?;
    }
    Ok(PyConstraint {
        expr: expr.ast()?,
        lower,
        upper,
    })
}

/// The symbols of one aircraft (`ctp.state()`) or of one side of a pair
/// (`a, b = ctp.pair()`), as attributes: `s.v`, `s.h`, `a.x`, ...
#[pyclass(name = "State", module = "ctp", frozen)]
pub struct PyState {
    /// `""` for a vehicle, `"a."` / `"b."` for a side of a pair.
    prefix: &'static str,
}

impl PyState {
    fn names(&self) -> Vec<String> {
        if self.prefix.is_empty() {
            VEHICLE_SYMBOLS.iter().map(|s| s.0.to_string()).collect()
        } else {
            PAIR_SYMBOLS
                .iter()
                .filter_map(|s| s.0.strip_prefix(self.prefix))
                .map(String::from)
                .collect()
        }
    }
}

#[pymethods]
impl PyState {
    fn __getattr__(&self, name: &str) -> PyResult<PyExpr> {
        if self.names().iter().any(|n| n == name) {
            Ok(PyExpr {
                ast: Ast::sym(format!("{}{name}", self.prefix)),
            })
        } else {
            Err(PyAttributeError::new_err(format!(
                "unknown symbol '{}{name}'; known: {}",
                self.prefix,
                self.names().join(", ")
            )))
        }
    }
    fn __dir__(&self) -> Vec<String> {
        self.names()
    }
    fn __repr__(&self) -> String {
        match self.prefix {
            "" => "ctp.state()".into(),
            p => format!("<ctp.State {}>", p.trim_end_matches('.')),
        }
    }
}

/// The state of one aircraft, SI units: attributes `t` (s), `T` (duration,
/// s), `x`, `y`, `h` (m), `vx`, `vy`, `vh`, `v` (m/s), `gamma`, `psi`, `mu`
/// (rad), `n_x`, `n_h` (g), `ax`, `ay`, `ah` (m/s^2), `A`, `B` (the smooth
/// bank forms n_h cos mu, n_h sin mu), each an `Expr`.
#[pyfunction]
fn state() -> PyState {
    PyState { prefix: "" }
}

/// Two aircraft at a common true time, for pairwise terms: `a, b =
/// ctp.pair()`, attributes `x`, `y`, `h` (m), `t`, `T` (s).
#[pyfunction]
fn pair() -> (PyState, PyState) {
    (PyState { prefix: "a." }, PyState { prefix: "b." })
}

/// A named constant of a term, given its value by `constants={name: value}`
/// when the term is added (or `pi`, `g`).
#[pyfunction]
fn constant(name: &str) -> PyExpr {
    PyExpr {
        ast: Ast::sym(name),
    }
}

macro_rules! functions1 {
    ($($name:ident),*) => {
        $(
            #[doc = concat!("`", stringify!($name), "(x)` as an expression.")]
            #[pyfunction]
            fn $name(x: Operand) -> PyResult<PyExpr> {
                Ok(PyExpr { ast: Ast::call(stringify!($name), vec![x.ast()?]) })
            }
        )*
    };
}
functions1!(sqrt, exp, log, sin, cos, tan, asin, acos, atan, sinh, cosh, tanh, abs);

/// `atan2(y, x)` as an expression (smooth everywhere but the origin).
#[pyfunction]
fn atan2(y: Operand, x: Operand) -> PyResult<PyExpr> {
    Ok(PyExpr {
        ast: Ast::call("atan2", vec![y.ast()?, x.ast()?]),
    })
}

/// `min(a, b)` as an expression (nonsmooth where a = b).
#[pyfunction]
fn min(a: Operand, b: Operand) -> PyResult<PyExpr> {
    Ok(PyExpr {
        ast: Ast::call("min", vec![a.ast()?, b.ast()?]),
    })
}

/// `max(a, b)` as an expression (nonsmooth where a = b).
#[pyfunction]
fn max(a: Operand, b: Operand) -> PyResult<PyExpr> {
    Ok(PyExpr {
        ast: Ast::call("max", vec![a.ast()?, b.ast()?]),
    })
}

/// Expression text from an `Expr`, a number or a string.
fn expr_text(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(s) = obj.extract::<String>() {
        return Ok(s);
    }
    match obj.extract::<Operand>() {
        Ok(o) => Ok(o.ast()?.to_string()),
        Err(_) => Err(PyTypeError::new_err(format!(
            "expected a ctp.Expr, a number or expression text, not {}",
            obj.get_type().name()?
        ))),
    }
}

/// Append `spec` to the scenario (validated; unchanged on error).
fn push(sc: &mut PyScenario, spec: TermSpec) -> PyResult<()> {
    sc.edit(|s| {
        s.terms.push(spec);
        Ok(())
    })
}

/// `Scenario.add_constraint`: a constraint term of `kind`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn add_constraint(
    sc: &mut PyScenario,
    name: &str,
    constraint: &Bound<'_, PyAny>,
    kind: &str,
    units: &str,
    vehicles: Option<Vec<String>>,
    constants: Option<BTreeMap<String, f64>>,
) -> PyResult<()> {
    let kind = match kind {
        "path" => TermKind::Path,
        "initial" => TermKind::Initial,
        "terminal" => TermKind::Terminal,
        "pairwise" => TermKind::Pairwise,
        k => {
            return Err(PyValueError::new_err(format!(
                "kind {k:?} is not a constraint kind (known: path, initial, terminal, pairwise)"
            )))
        }
    };
    let c: PyConstraint = constraint.extract().map_err(|_| {
        PyTypeError::new_err(
            "constraint must be a ctp.Constraint: compare an expression, e.g. s.v >= 150",
        )
    })?;
    push(
        sc,
        TermSpec {
            name: name.into(),
            kind,
            expr: c.expr.to_string(),
            lower: c.lower,
            upper: c.upper,
            units: units.into(),
            weight: None,
            vehicles,
            constants: constants.unwrap_or_default(),
        },
    )
}

/// `Scenario.add_cost`: a running (integral over the mission, mean in
/// virtual time), terminal or duration cost.
pub(crate) fn add_cost(
    sc: &mut PyScenario,
    name: &str,
    expr: &Bound<'_, PyAny>,
    kind: &str,
    weight: f64,
    vehicles: Option<Vec<String>>,
    constants: Option<BTreeMap<String, f64>>,
) -> PyResult<()> {
    let kind = match kind {
        "running" | "running_cost" => TermKind::RunningCost,
        "terminal" | "terminal_cost" => TermKind::TerminalCost,
        "duration" | "duration_cost" => TermKind::DurationCost,
        k => {
            return Err(PyValueError::new_err(format!(
                "kind {k:?} is not a cost kind (known: running, terminal, duration)"
            )))
        }
    };
    push(
        sc,
        TermSpec {
            name: name.into(),
            kind,
            expr: expr_text(expr)?,
            lower: None,
            upper: None,
            units: String::new(),
            weight: Some(weight),
            vehicles,
            constants: constants.unwrap_or_default(),
        },
    )
}

/// `Scenario.remove_term`.
pub(crate) fn remove_term(sc: &mut PyScenario, name: &str) -> PyResult<()> {
    sc.edit(|s| {
        let Some(i) = s.terms.iter().position(|t| t.name == name) else {
            return Err(ctp_pipeline::model::scenario::ScenarioError::UnknownName {
                path: "terms".into(),
                value: name.into(),
                kind: "term",
                known: s
                    .terms
                    .iter()
                    .map(|t| t.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        s.terms.remove(i);
        Ok(())
    })
}

/// Register the classes and functions in the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyExpr>()?;
    m.add_class::<PyConstraint>()?;
    m.add_class::<PyState>()?;
    m.add_function(wrap_pyfunction!(state, m)?)?;
    m.add_function(wrap_pyfunction!(pair, m)?)?;
    m.add_function(wrap_pyfunction!(constant, m)?)?;
    m.add_function(wrap_pyfunction!(bounded, m)?)?;
    m.add_function(wrap_pyfunction!(sqrt, m)?)?;
    m.add_function(wrap_pyfunction!(exp, m)?)?;
    m.add_function(wrap_pyfunction!(log, m)?)?;
    m.add_function(wrap_pyfunction!(sin, m)?)?;
    m.add_function(wrap_pyfunction!(cos, m)?)?;
    m.add_function(wrap_pyfunction!(tan, m)?)?;
    m.add_function(wrap_pyfunction!(asin, m)?)?;
    m.add_function(wrap_pyfunction!(acos, m)?)?;
    m.add_function(wrap_pyfunction!(atan, m)?)?;
    m.add_function(wrap_pyfunction!(sinh, m)?)?;
    m.add_function(wrap_pyfunction!(cosh, m)?)?;
    m.add_function(wrap_pyfunction!(tanh, m)?)?;
    m.add_function(wrap_pyfunction!(abs, m)?)?;
    m.add_function(wrap_pyfunction!(atan2, m)?)?;
    m.add_function(wrap_pyfunction!(min, m)?)?;
    m.add_function(wrap_pyfunction!(max, m)?)?;
    debug_assert_eq!(function_names().len(), 16);
    Ok(())
}
