//! `ctp.replan`, the warm start of `ctp.solve(sc, init=...)` and the
//! multipliers of a `Result` by row name (docs/replanning.md).

use crate::py::{json_dumps, py_err, scenario_arg, solution_arg, to_py, SolveResult};
use ctp_pipeline::model::declare::{pair_label, pair_row_name, row_name, Kind};
use ctp_pipeline::model::scenario::Scenario;
use ctp_pipeline::model::solution::SolutionFile;
use ctp_pipeline::model::Mission;
use ctp_pipeline::output::try_trajectories;
use ctp_pipeline::pipeline::{all_terms, Init, Multipliers, SolveOptions};
use ctp_pipeline::replan::{derive, file_sha256, replan as replan_pipeline, Event};
use ctp_pipeline::CtpError as RsError;
use pyo3::exceptions::{PyKeyError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

fn usage(msg: String) -> PyErr {
    py_err(RsError::Usage(msg))
}

/// The `multipliers` key of a solution file, when it has one.
fn file_multipliers(sol: &SolutionFile) -> PyResult<Option<Multipliers>> {
    sol.extra
        .get("multipliers")
        .map(|v| {
            serde_json::from_value(v.clone()).map_err(|e| {
                usage(format!(
                    "the solution's `multipliers` is not a multiplier record: {e}"
                ))
            })
        })
        .transpose()
}

/// A warm start from a `Result` or a solution file of `sc` (path, JSON
/// text or dict): its trajectories and multipliers.
pub(crate) fn init_arg(sc: &Scenario, obj: &Bound<'_, PyAny>) -> PyResult<Init> {
    if let Ok(r) = obj.cast::<SolveResult>() {
        let r = r.get();
        return Ok(Init {
            trajectories: r.report.trajectories.clone(),
            multipliers: Some(r.report.multipliers.clone()),
        });
    }
    let sol = solution_arg(sc, obj)?;
    let trajectories = try_trajectories(&Mission::from_scenario(sc), &sol)
        .map_err(|e| py_err(RsError::from(e)))?;
    Ok(Init {
        trajectories,
        multipliers: file_multipliers(&sol)?,
    })
}

/// The events argument: one dict or a list of dicts, as the JSON events.
fn events_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<Event>> {
    let Some(obj) = obj else {
        return Ok(Vec::new());
    };
    let items: Vec<Bound<'_, PyAny>> = if obj.is_instance_of::<PyDict>() {
        vec![obj.clone()]
    } else if let Ok(l) = obj.cast::<PyList>() {
        l.iter().collect()
    } else {
        return Err(PyTypeError::new_err(format!(
            "events must be a dict or a list of dicts, not {}",
            obj.get_type().name()?
        )));
    };
    items
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let text = json_dumps(e)?;
            serde_json::from_str::<Event>(&text).map_err(|err| {
                usage(format!(
                    "event {}: {err} (kinds: threat, no_fly_zone, target_moved, aircraft_lost, timing, measured_state)",
                    i + 1
                ))
            })
        })
        .collect()
}

/// The parent of a re-plan: its scenario, the SHA-256 of its file (for a
/// `Result` or JSON, of the file `save` writes), trajectories and
/// multipliers.
type Parent = (
    Scenario,
    String,
    Vec<ctp_pipeline::model::Trajectory>,
    Option<Multipliers>,
);

fn parent_arg(plan: &Bound<'_, PyAny>, scenario: Option<&Bound<'_, PyAny>>) -> PyResult<Parent> {
    let sc = scenario.map(scenario_arg).transpose()?;
    if let Ok(r) = plan.cast::<SolveResult>() {
        let r = r.get();
        let sc = sc.unwrap_or_else(|| r.scenario.clone());
        let file = solution_arg(&sc, plan)?;
        let mut text = file
            .to_json_string()
            .map_err(|e| py_err(RsError::from(e)))?;
        text.push('\n');
        let m = Some(r.report.multipliers.clone());
        return Ok((
            sc,
            file_sha256(text.as_bytes()),
            r.report.trajectories.clone(),
            m,
        ));
    }
    let Some(sc) = sc else {
        return Err(usage(
            "replan: a plan given as a solution file needs scenario= (the scenario it was solved for)".into(),
        ));
    };
    let sol = solution_arg(&sc, plan)?;
    let is_text = plan.is_instance_of::<PyDict>()
        || plan
            .extract::<String>()
            .is_ok_and(|t| t.trim_start().starts_with('{'));
    let bytes = if is_text {
        let mut t = sol.to_json_string().map_err(|e| py_err(RsError::from(e)))?;
        t.push('\n');
        t.into_bytes()
    } else {
        let p: std::path::PathBuf = plan.extract()?;
        std::fs::read(&p).map_err(|source| {
            py_err(RsError::Io {
                path: p.display().to_string(),
                source,
            })
        })?
    };
    let traj = try_trajectories(&Mission::from_scenario(&sc), &sol)
        .map_err(|e| py_err(RsError::from(e)))?;
    let m = file_multipliers(&sol)?;
    Ok((sc, file_sha256(&bytes), traj, m))
}

/// Re-plan in flight, as `ctp replan`: each aircraft starts at its planned
/// state at `at` seconds (or a measured one), the events apply in order,
/// and the remainder is solved warm-started from the plan (its refinement
/// points and multipliers carried) through the whole pipeline, verified.
///
/// plan: a `Result`, or a solution file (path, JSON text or dict) with
/// `scenario=`. events: a dict or a list of dicts, as the JSON event files
/// (`{"kind": "threat", "name": "POP1", "center": [x, y, 0], "radius": r}`;
/// kinds threat, no_fly_zone, target_moved, aircraft_lost, timing,
/// measured_state). solver, max_iter, tol, options, max_evals as in
/// `solve`; time_limit (s) of the whole re-plan, default 60 as `ctp replan`.
///
/// Returns a `Result` of the derived scenario (`res.scenario`), whose
/// `replan` is the record and junction, and whose `save` writes the file
/// `ctp replan --out` writes (`ctp check SCENARIO NEW --parent PLAN`
/// verifies it against the parent saved with `plan.save`). A re-plan that
/// does not converge is returned with its status (check `res.success`);
/// bad input raises UsageError with the CLI's message.
#[pyfunction]
#[pyo3(signature = (plan, at, events=None, scenario=None, solver="sqp", time_limit=60.0,
                    max_iter=300, tol=None, options=None, max_evals=None))]
#[allow(clippy::too_many_arguments)]
fn replan(
    py: Python<'_>,
    plan: &Bound<'_, PyAny>,
    at: f64,
    events: Option<&Bound<'_, PyAny>>,
    scenario: Option<&Bound<'_, PyAny>>,
    solver: &str,
    time_limit: f64,
    max_iter: usize,
    tol: Option<f64>,
    options: Option<&Bound<'_, PyDict>>,
    max_evals: Option<&Bound<'_, PyAny>>,
) -> PyResult<SolveResult> {
    let (sc, sha, traj, mult) = parent_arg(plan, scenario)?;
    let events = events_arg(events)?;
    let mut opts = SolveOptions {
        solver: solver.to_string(),
        registry: crate::py::registry(),
        ..SolveOptions::default()
    };
    crate::settings_py::Common {
        max_iter,
        tol,
        options,
        separation_margin: None,
        time_limit: Some(time_limit),
        max_evals,
    }
    .apply(&mut opts)?;
    let rr = py
        .detach(|| {
            let d = derive(&sc, &traj, mult.as_ref(), &sha, at, &events)?;
            replan_pipeline(d, &opts, &mut |_| {})
        })
        .map_err(py_err)?;
    let extra = rr
        .solution_file()
        .extra
        .into_iter()
        .filter(|(k, _)| ["replan", "junction", "parent_remainder_holds"].contains(&k.as_str()))
        .collect();
    Ok(SolveResult {
        report: rr.report,
        scenario: rr.replan.scenario,
        extra,
    })
}

/// The row families of a solve's terms: `(name, on the grid)` for every
/// vehicle path row (`UCAV1.n_h`, one multiplier per grid point), initial
/// and terminal row (`UCAV1.terminal.x`), pairwise row
/// (`separation[UCAV1,UCAV2]`, on the grid) and timing row.
fn row_families(r: &SolveResult) -> Vec<(String, bool)> {
    let ms = &r.report.mission;
    let Ok(terms) = all_terms(&r.scenario, ms, &SolveOptions::default()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (j, v) in ms.vehicles.iter().enumerate() {
        for t in terms.vehicle.iter().filter(|t| t.applies(j)) {
            if t.kind().is_cost() {
                continue;
            }
            for row in t.rows(j) {
                out.push((row_name(&v.name, &row.name, None), t.kind() == Kind::Path));
            }
        }
    }
    for t in &terms.pair {
        for j in 0..ms.vehicles.len() {
            for k in j + 1..ms.vehicles.len() {
                if !t.applies(j, k) {
                    continue;
                }
                let label = pair_label(t.name(), &ms.vehicles[j].name, &ms.vehicles[k].name);
                for row in t.rows(j, k) {
                    let name = pair_row_name(&label, t.name(), &row.name, "");
                    out.push((name.trim_end_matches("[]").to_string(), true));
                }
            }
        }
    }
    for t in &terms.durations {
        for (_, rows) in t.blocks() {
            out.extend(rows.into_iter().map(|row| (row.name, false)));
        }
    }
    out
}

/// `Result.multipliers(name=None)`: see its docstring in py.rs.
pub(crate) fn multipliers<'py>(
    py: Python<'py>,
    r: &SolveResult,
    name: Option<&str>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = &r.report.multipliers;
    let Some(name) = name else {
        let d = PyDict::new(py);
        for (row, l) in &m.rows {
            d.set_item(row, l)?;
        }
        return Ok(d.into_any());
    };
    if let Some((_, l)) = m.rows.iter().find(|(row, _)| row == name) {
        return Ok(l.into_pyobject(py)?.into_any());
    }
    if let Some(v) = m.grid(name) {
        return to_py(py, &v);
    }
    let families = row_families(r);
    match families.iter().find(|(f, _)| f == name) {
        Some((_, true)) => to_py(py, &vec![0.0; m.collocation_intervals + 1]),
        Some((_, false)) => Ok(0.0f64.into_pyobject(py)?.into_any()),
        None => {
            let names: Vec<&str> = families.iter().map(|(f, _)| f.as_str()).collect();
            Err(PyKeyError::new_err(format!(
                "no row {name:?} in the solve; its rows are {}",
                names.join(", ")
            )))
        }
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(replan, m)?)?;
    Ok(())
}
