//! The `ctp` extension module (pyo3 0.30): its exceptions, JSON helpers,
//! the registry and the module itself. The classes and functions live by
//! concern: [`crate::scenario_py`] (`Scenario`), [`crate::result_py`]
//! (`Result`), [`crate::solve_py`] (`solve`, `check`),
//! [`crate::settings_py`] (the settings shared by `solve` and `replan`),
//! [`crate::replan_py`] (`replan`), [`crate::suite`] (`ctp.suite`).

pub(crate) use crate::result_py::SolveResult;
pub(crate) use crate::scenario_py::{scenario_arg, PyScenario};
pub(crate) use crate::solve_py::solution_arg;
use ctp_pipeline::model::scenario::ScenarioError as RsScenarioError;
use ctp_pipeline::output::SAMPLES;
use ctp_pipeline::CtpError as RsError;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pyo3::create_exception!(
    ctp,
    CtpError,
    PyValueError,
    "Base class of every ctp error; str(e) is the message the ctp command prints after `ctp: error: `."
);
pyo3::create_exception!(
    ctp,
    ScenarioError,
    CtpError,
    "Bad scenario: unreadable file, JSON/schema error or a failed validation rule."
);
pyo3::create_exception!(
    ctp,
    SolutionError,
    CtpError,
    "Bad solution file or JSON, or a solution that cannot be written."
);
pyo3::create_exception!(ctp, ModelError, CtpError, "The model could not be built.");
pyo3::create_exception!(
    ctp,
    SolverError,
    CtpError,
    "Solver unknown, not compiled in, misconfigured, or failed internally."
);
pyo3::create_exception!(ctp, UsageError, CtpError, "Inconsistent options.");
pyo3::create_exception!(ctp, OutputError, CtpError, "A file could not be written.");

/// The Python exception for a ctp error; the message is its Display, i.e.
/// what the CLI prints after `ctp: error: `.
pub(crate) fn py_err(e: RsError) -> PyErr {
    let msg = e.to_string();
    match e {
        RsError::Scenario(_) => ScenarioError::new_err(msg),
        RsError::Solution(_) => SolutionError::new_err(msg),
        RsError::Model(_) => ModelError::new_err(msg),
        RsError::NonFinite(_) => ModelError::new_err(msg),
        RsError::Solver(_) => SolverError::new_err(msg),
        RsError::Usage(_) => UsageError::new_err(msg),
        RsError::Io { .. } => OutputError::new_err(msg),
        RsError::Impossible(_) => ScenarioError::new_err(msg),
        RsError::Export(_) => ModelError::new_err(msg),
    }
}

pub(crate) fn scenario_err(e: RsScenarioError) -> PyErr {
    py_err(RsError::from(e))
}

/// The matplotlib drawing of `Result.plot_3d`.
pub(crate) const PLOT_SOURCE: &str = include_str!("plot.py");

/// Python helpers: JSON with numpy scalars and arrays accepted.
const HELPERS: &std::ffi::CStr = cr#"
import json

def _default(o):
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"Object of type {type(o).__name__} is not JSON serializable")

def dumps(o):
    return json.dumps(o, default=_default, allow_nan=True)
"#;

/// `json.dumps(obj)` (numpy values become lists / numbers).
pub(crate) fn json_dumps(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let helpers = PyModule::from_code(obj.py(), HELPERS, c"ctp_helpers.py", c"ctp_helpers")?;
    helpers.getattr("dumps")?.call1((obj,))?.extract()
}

/// `json.loads(text)`.
pub(crate) fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// A Rust value as Python objects (floats stay exact, NaN and inf kept).
pub(crate) fn to_py<'py, T: serde::Serialize + ?Sized>(
    py: Python<'py>,
    v: &T,
) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, v).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The backends this module knows: the built-in ones
/// (`Registry::builtin`; the external adapter crates are compiled into the
/// `ctp` binary, not into the wheel).
pub fn registry() -> ctp_pipeline::solvers::Registry {
    ctp_pipeline::solvers::Registry::builtin()
}

/// Names of the solver backends compiled into this module.
#[pyfunction]
fn available_solvers() -> Vec<&'static str> {
    registry().names()
}

/// Cooperative trajectory planning for several UCAVs (differential
/// flatness, B-splines, NLP backends): Python bindings of the `ctp`
/// library. See python/README.md.
#[pymodule]
#[pyo3(name = "ctp")]
fn ctp_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<PyScenario>()?;
    m.add_class::<SolveResult>()?;
    crate::solve_py::register(m)?;
    m.add_function(wrap_pyfunction!(available_solvers, m)?)?;
    m.add("CtpError", py.get_type::<CtpError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SolutionError", py.get_type::<SolutionError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("UsageError", py.get_type::<UsageError>())?;
    m.add("OutputError", py.get_type::<OutputError>())?;
    crate::expr_py::register(m)?;
    m.add("SAMPLES", SAMPLES)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    crate::suite::register(m)?;
    crate::replan_py::register(m)?;
    Ok(())
}
