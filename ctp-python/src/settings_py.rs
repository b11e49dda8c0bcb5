//! The settings `ctp.solve` and `ctp.replan` share, as the CLI's flags:
//! `max_iter`, `tol`, `options` (`--option`), `separation_margin`,
//! `time_limit` and `max_evals` (`--max-evals KIND=N,...`, the evaluation
//! budget `ctp_solvers::Settings::budget` that stops the run's backend at
//! a count: docs/suites.md, Budgets).

use crate::py::py_err;
use ctp_pipeline::pipeline::SolveOptions;
use ctp_pipeline::solvers::EvalBudget;
use ctp_pipeline::CtpError as RsError;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

/// The settings of one call (see the module).
pub(crate) struct Common<'a, 'py> {
    pub max_iter: usize,
    pub tol: Option<f64>,
    pub options: Option<&'a Bound<'py, PyDict>>,
    pub separation_margin: Option<f64>,
    pub time_limit: Option<f64>,
    pub max_evals: Option<&'a Bound<'py, PyAny>>,
}

impl Common<'_, '_> {
    /// Onto the pipeline's options (quiet: print level 0).
    pub(crate) fn apply(&self, opts: &mut SolveOptions) -> PyResult<()> {
        opts.settings = std::mem::take(&mut opts.settings)
            .with_max_iterations(self.max_iter)
            .with_print_level(0);
        if let Some(t) = self.tol {
            opts.settings = std::mem::take(&mut opts.settings)
                .with_feasibility_tol(t)
                .with_optimality_tol(t);
        }
        if let Some(b) = self.max_evals {
            opts.settings.budget = budget_arg(b)?;
        }
        solve_extras(opts, self.options, self.separation_margin, self.time_limit)
    }
}

/// The `max_evals` argument: a dict `{"objective": 500, "jacobian": 200}`
/// or the CLI's text `"objective=500,jacobian=200"`; kinds objective,
/// gradient, constraints, jacobian, hessian, each a positive integer.
/// A bad one raises UsageError with the CLI's message.
pub(crate) fn budget_arg(obj: &Bound<'_, PyAny>) -> PyResult<EvalBudget> {
    let text = if let Ok(d) = obj.cast::<PyDict>() {
        let mut parts = Vec::new();
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyTypeError::new_err("max_evals: keys must be str (objective, gradient, constraints, jacobian, hessian)")
            })?;
            if v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(PyTypeError::new_err(format!(
                    "max_evals[{key:?}]: expected a positive integer, got a bool"
                )));
            }
            let n: i64 = v.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "max_evals[{key:?}]: expected a positive integer, got {}",
                    v.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })?;
            parts.push(format!("{key}={n}"));
        }
        parts.join(",")
    } else if obj.is_instance_of::<PyString>() {
        obj.extract::<String>()?
    } else {
        return Err(PyTypeError::new_err(format!(
            "max_evals must be a dict or a str such as \"objective=500,jacobian=200\", not {}",
            obj.get_type().name()?
        )));
    };
    text.parse::<EvalBudget>()
        .map_err(|e| py_err(RsError::Usage(format!("max_evals: {e}"))))
}

/// The `options`, `separation_margin` and `time_limit` arguments of
/// `ctp.solve` onto the pipeline's options.
pub(crate) fn solve_extras(
    opts: &mut SolveOptions,
    options: Option<&Bound<'_, PyDict>>,
    separation_margin: Option<f64>,
    time_limit: Option<f64>,
) -> PyResult<()> {
    if let Some(d) = options {
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "options: keys must be str, not {}",
                    k.get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_default()
                ))
            })?;
            let value: String = match v.extract::<String>() {
                Ok(s) => s,
                Err(_) => v.str()?.extract()?,
            };
            opts.settings = std::mem::take(&mut opts.settings).with_option(key, value);
        }
    }
    if let Some(m) = separation_margin {
        if m.is_nan() || m < 0.0 {
            return Err(PyValueError::new_err(format!(
                "separation_margin must be >= 0 m (or inf), got {m}"
            )));
        }
        opts.separation_margin = m;
    }
    if let Some(t) = time_limit {
        if t.is_nan() || t <= 0.0 {
            return Err(PyValueError::new_err(format!(
                "time_limit must be > 0 s, got {t}"
            )));
        }
        // the whole run's limit, as `ctp solve --time-limit`: every stage
        // gets what is left
        opts.time_limit_s = t;
    }
    Ok(())
}
