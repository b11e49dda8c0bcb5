//! `ctp.solve` and `ctp.check`.

use crate::py::{json_dumps, py_err, registry, scenario_arg, to_py, SolveResult};
use crate::result_py::check_dict;
use ctp_pipeline::model::scenario::Scenario;
use ctp_pipeline::model::solution::SolutionFile;
use ctp_pipeline::model::verify::{check as check_trajectories, CheckOptions};
use ctp_pipeline::model::Mission;
use ctp_pipeline::output::{load_solution, trajectories};
use ctp_pipeline::pipeline::{solve as solve_pipeline, SolveOptions};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use std::path::PathBuf;

/// Solve a scenario: the pipeline of `ctp solve` (multiresolution grids,
/// fine-grid refinement, independent check) with the same defaults, so
/// the figures equal the CLI's bit for bit.
///
/// scenario: a `Scenario` or a path. solver: `sqp`, `ipopt` or `alm`
/// (see `available_solvers()`). formulation: `flat` (B-spline flat
/// outputs, the paper's method) or `collocation` (trapezoidal direct
/// collocation baseline), as `--formulation`. collocation / control_points: override the
/// scenario's N_c / m. multiresolution=False solves only the final grid
/// (`--no-multiresolution`); refine=False skips refinement (`--no-refine`).
/// coarse_max_iter: iteration budget of each coarse grid (default 100), as
/// `--coarse-max-iter`. max_iter: iteration limit per NLP solve. tol: feasibility and optimality
/// tolerance (default 1e-6). options: backend options as a dict
/// (`{"mu_strategy": "adaptive"}` for Ipopt, `{"qp": "clarabel"}` for the
/// SQP; values are passed as text, as `--option KEY=VALUE`).
/// separation_margin: collision rows are kept where two aircraft come within
/// safety radius + this (m; `float("inf")` keeps every row), as
/// `--separation-margin`. time_limit: wall-time limit of the whole run (s),
/// as `--time-limit`. init: a warm start, as `--init`: a `Result` or a
/// solution file of the same scenario (path, JSON text or dict); its
/// trajectories and multipliers by row name, the coarse grids skipped.
/// max_evals: the evaluation budget of the whole run, as `--max-evals`: a
/// dict `{"objective": 500, "jacobian": 200}` or the text
/// `"objective=500,jacobian=200"` (kinds objective, gradient, constraints,
/// jacobian, hessian); the backend stops when a count reaches its limit,
/// status `evaluation_limit`, and every stage gets what the earlier ones
/// left. The GIL is released while solving.
/// Raises ScenarioError, ModelError, SolverError or UsageError.
#[pyfunction]
#[pyo3(signature = (scenario, solver="sqp", collocation=None, control_points=None,
                    multiresolution=true, refine=true, max_iter=300, tol=None,
                    formulation="flat", options=None, separation_margin=None,
                    time_limit=None, coarse_max_iter=100, init=None, max_evals=None))]
#[allow(clippy::too_many_arguments)]
fn solve(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    solver: &str,
    collocation: Option<usize>,
    control_points: Option<usize>,
    multiresolution: bool,
    refine: bool,
    max_iter: usize,
    tol: Option<f64>,
    formulation: &str,
    options: Option<&Bound<'_, PyDict>>,
    separation_margin: Option<f64>,
    time_limit: Option<f64>,
    coarse_max_iter: usize,
    init: Option<&Bound<'_, PyAny>>,
    max_evals: Option<&Bound<'_, PyAny>>,
) -> PyResult<SolveResult> {
    let sc = scenario_arg(scenario)?;
    let init = init
        .map(|i| crate::replan_py::init_arg(&sc, i))
        .transpose()?;
    let mut opts = SolveOptions {
        formulation: formulation.parse().map_err(py_err)?,
        solver: solver.to_string(),
        collocation,
        control_points,
        multiresolution: multiresolution && init.is_none(),
        coarse_max_iterations: coarse_max_iter,
        init,
        refine,
        registry: registry(),
        ..SolveOptions::default()
    };
    crate::settings_py::Common {
        max_iter,
        tol,
        options,
        separation_margin,
        time_limit,
        max_evals,
    }
    .apply(&mut opts)?;
    let report = py.detach(|| solve_pipeline(&sc, &opts)).map_err(py_err)?;
    Ok(SolveResult::new(report, sc))
}

/// The solution argument of `check`.
pub(crate) fn solution_arg(sc: &Scenario, obj: &Bound<'_, PyAny>) -> PyResult<SolutionFile> {
    let sol_err = |e: ctp_pipeline::model::solution::SolutionError| py_err(e.into());
    if let Ok(r) = obj.cast::<SolveResult>() {
        let sol = r.get().file();
        sol.validate_against(sc).map_err(sol_err)?;
        return Ok(sol);
    }
    let text = if obj.is_instance_of::<PyDict>() {
        Some(json_dumps(obj)?)
    } else if obj.is_instance_of::<PyString>() {
        let s: String = obj.extract()?;
        s.trim_start().starts_with('{').then_some(s)
    } else {
        None
    };
    if let Some(text) = text {
        let sol = SolutionFile::from_json_str(&text).map_err(sol_err)?;
        sol.validate_against(sc).map_err(sol_err)?;
        return Ok(sol);
    }
    match obj.extract::<PathBuf>() {
        Ok(p) => load_solution(sc, &p.to_string_lossy()).map_err(py_err),
        Err(_) => Err(PyTypeError::new_err(format!(
            "solution must be a path, JSON text, a dict or a ctp.Result, not {}",
            obj.get_type().name()?
        ))),
    }
}

/// Verify a solution independently on the 20x fine grid, as `ctp check`
/// does. scenario: a `Scenario` or a path; solution: a path to a solution
/// file, its JSON text, its dict, or a `Result`. Returns the check report
/// as a dict (`objective`, `vehicles`, `min_separation_m`,
/// `max_violation`, `violations`, `tolerance`, ...) with `optimality`
/// (the KKT residual from the file's multipliers, or why it is not
/// checked: `ctp_pipeline::kkt`) and `holds` (bool: feasibility, and
/// optimality where checked) added. Raises ScenarioError / SolutionError
/// for bad input.
#[pyfunction]
fn check<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    solution: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let sc = scenario_arg(scenario)?;
    let sol = solution_arg(&sc, solution)?;
    let (rep, optimality) = py.detach(|| {
        let mission = Mission::from_scenario(&sc);
        let traj = trajectories(&mission, &sol);
        let rep = check_trajectories(&mission, &traj, &CheckOptions::for_mission(&mission));
        // first-order optimality with the file's multipliers, as `ctp check`
        (
            rep,
            ctp_pipeline::kkt::optimality(&sc, &sol, &traj, &Default::default()),
        )
    });
    let d = check_dict(py, &rep)?;
    d.set_item("optimality", to_py(py, &optimality)?)?;
    d.set_item("holds", rep.holds() && optimality.holds() != Some(false))?;
    Ok(d)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    Ok(())
}
