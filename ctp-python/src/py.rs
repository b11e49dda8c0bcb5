//! The `ctp` extension module (pyo3 0.30).

use ctp_pipeline::model::scenario::{Scenario, ScenarioError as RsScenarioError};
use ctp_pipeline::model::solution::SolutionFile;
use ctp_pipeline::model::verify::{check as check_trajectories, CheckOptions, CheckReport};
use ctp_pipeline::model::Mission;
use ctp_pipeline::output::{
    load_solution, samples as sample_json, solution_file, trajectories, SAMPLES,
};
use ctp_pipeline::pipeline::{solve as solve_pipeline, SolveOptions, SolveReport};
use ctp_pipeline::CtpError as RsError;
use numpy::IntoPyArray;
use pyo3::exceptions::{PyIndexError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use std::path::PathBuf;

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

fn scenario_err(e: RsScenarioError) -> PyErr {
    py_err(RsError::from(e))
}

/// The matplotlib drawing of `Result.plot_3d`.
const PLOT_SOURCE: &str = include_str!("plot.py");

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
fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// A Rust value as Python objects (floats stay exact, NaN and inf kept).
pub(crate) fn to_py<'py, T: serde::Serialize + ?Sized>(
    py: Python<'py>,
    v: &T,
) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, v).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// A mission scenario (the JSON file format of `scenarios/README.md`).
///
/// Build one with `Scenario.load(path)`, `Scenario.from_json(text)` or
/// `Scenario.from_dict(d)`; each validates and raises `ScenarioError`
/// with the message of the `ctp` command. For edits beyond the helpers,
/// round-trip through a dict: `d = sc.to_dict(); ...; sc = Scenario.from_dict(d)`.
/// The helpers (`set_collocation`, `move_threat`, ...) change the scenario
/// in place and validate; on an error the scenario is left unchanged.
#[pyclass(name = "Scenario", module = "ctp", eq)]
#[derive(Clone, PartialEq)]
pub struct PyScenario {
    inner: Scenario,
}

impl PyScenario {
    /// Apply `f` to a copy, validate, then keep it.
    pub(crate) fn edit(
        &mut self,
        f: impl FnOnce(&mut Scenario) -> Result<(), RsScenarioError>,
    ) -> PyResult<()> {
        let mut s = self.inner.clone();
        f(&mut s).map_err(scenario_err)?;
        s.validate().map_err(scenario_err)?;
        self.inner = s;
        Ok(())
    }
}

/// The element of `list` (the scenario key `path`) called `name`, or the
/// `UnknownName` error listing the known names.
fn find_mut<'a, T>(
    list: &'a mut [T],
    name: &str,
    get: impl Fn(&T) -> &str,
    path: &str,
    kind: &'static str,
) -> Result<&'a mut T, RsScenarioError> {
    match list.iter().position(|x| get(x) == name) {
        Some(i) => Ok(&mut list[i]),
        None => Err(RsScenarioError::UnknownName {
            path: path.into(),
            value: name.into(),
            kind,
            known: list.iter().map(get).collect::<Vec<_>>().join(", "),
        }),
    }
}

#[pymethods]
impl PyScenario {
    /// Read, parse and validate a scenario file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: Scenario::load(&path).map_err(scenario_err)?,
        })
    }

    /// Parse and validate scenario JSON text.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: Scenario::from_json_str(text).map_err(scenario_err)?,
        })
    }

    /// Build and validate a scenario from a dict of the JSON schema (as
    /// returned by `to_dict`). Same as `from_json(json.dumps(d))`.
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::from_json(&json_dumps(d)?)
    }

    /// The scenario as a dict of the JSON schema (lists and dicts, freely
    /// modifiable; pass it back to `Scenario.from_dict`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_loads(py, &self.to_json()?)
    }

    /// The scenario as pretty JSON text (the scenario file format).
    fn to_json(&self) -> PyResult<String> {
        self.inner.to_json_string().map_err(scenario_err)
    }

    /// Write the scenario as a JSON file.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let mut text = self.to_json()?;
        text.push('\n');
        std::fs::write(&path, text).map_err(|source| {
            py_err(RsError::Io {
                path: path.display().to_string(),
                source,
            })
        })
    }

    /// An independent copy.
    fn copy(&self) -> Self {
        self.clone()
    }

    /// Scenario name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Vehicle names, in the scenario's order.
    #[getter]
    fn vehicle_names(&self) -> Vec<String> {
        self.inner.vehicles.iter().map(|v| v.name.clone()).collect()
    }

    /// Collocation intervals N_c of the final grid.
    #[getter]
    fn collocation_intervals(&self) -> usize {
        self.inner.discretization.collocation_intervals
    }

    /// B-spline control points per vehicle.
    #[getter]
    fn control_points(&self) -> usize {
        self.inner.discretization.control_points
    }

    /// Set the final collocation grid to `n` intervals. The coarse grids of
    /// `discretization.multiresolution` below `n` are kept and `n` ends the
    /// list.
    fn set_collocation(&mut self, n: usize) -> PyResult<()> {
        self.edit(|s| {
            let d = &mut s.discretization;
            d.collocation_intervals = n;
            d.multiresolution.retain(|&k| k < n);
            d.multiresolution.push(n);
            Ok(())
        })
    }

    /// Set the number of B-spline control points per vehicle.
    fn set_control_points(&mut self, m: usize) -> PyResult<()> {
        self.edit(|s| {
            s.discretization.control_points = m;
            Ok(())
        })
    }

    /// Move the threat `name` to `center` = [x, y, h] (m); optionally
    /// change its `radius` (m).
    #[pyo3(signature = (name, center, radius=None))]
    fn move_threat(&mut self, name: &str, center: [f64; 3], radius: Option<f64>) -> PyResult<()> {
        self.edit(|s| {
            let t = find_mut(&mut s.threats, name, |t| &t.name, "threats", "threat")?;
            t.center = center;
            if let Some(r) = radius {
                t.radius = r;
            }
            Ok(())
        })
    }

    /// Move the no-fly zone `name` to `center` = [x, y] (m); optionally
    /// change its `radius` (m).
    #[pyo3(signature = (name, center, radius=None))]
    fn move_no_fly_zone(
        &mut self,
        name: &str,
        center: [f64; 2],
        radius: Option<f64>,
    ) -> PyResult<()> {
        self.edit(|s| {
            let z = find_mut(
                &mut s.no_fly_zones,
                name,
                |z| &z.name,
                "no_fly_zones",
                "no-fly zone",
            )?;
            z.center = center;
            if let Some(r) = radius {
                z.radius = r;
            }
            Ok(())
        })
    }

    /// Move the radar `name` to `position` = [x, y, h] (m).
    fn move_radar(&mut self, name: &str, position: [f64; 3]) -> PyResult<()> {
        self.edit(|s| {
            let r = find_mut(&mut s.radars, name, |r| &r.name, "radars", "radar")?;
            r.position = position;
            Ok(())
        })
    }

    /// Move the target `name` to `position` = [x, y, h] (m).
    fn move_target(&mut self, name: &str, position: [f64; 3]) -> PyResult<()> {
        self.edit(|s| {
            let t = find_mut(&mut s.targets, name, |t| &t.name, "targets", "target")?;
            t.position = position;
            Ok(())
        })
    }

    /// Append a constraint term (`scenarios/README.md`, "Expression
    /// terms"): `constraint` is a `ctp.Constraint` (`s.v >= 150 + 0.02*s.h`),
    /// `kind` `path`, `initial`, `terminal` or `pairwise`, `units` those of
    /// the value and bounds (`""`, `m`, `m/s`, `s`, `rad`, `g`, ...; they set
    /// the row's scale), `vehicles` the vehicles it applies to (default all),
    /// `constants` named constants of the expression. Validates.
    #[pyo3(signature = (name, constraint, kind="path", units="", vehicles=None, constants=None))]
    fn add_constraint(
        &mut self,
        name: &str,
        constraint: &Bound<'_, PyAny>,
        kind: &str,
        units: &str,
        vehicles: Option<Vec<String>>,
        constants: Option<std::collections::BTreeMap<String, f64>>,
    ) -> PyResult<()> {
        crate::expr_py::add_constraint(self, name, constraint, kind, units, vehicles, constants)
    }

    /// `add_constraint(name, constraint, kind="path", ...)`.
    #[pyo3(signature = (name, constraint, units="", vehicles=None, constants=None))]
    fn add_path_constraint(
        &mut self,
        name: &str,
        constraint: &Bound<'_, PyAny>,
        units: &str,
        vehicles: Option<Vec<String>>,
        constants: Option<std::collections::BTreeMap<String, f64>>,
    ) -> PyResult<()> {
        crate::expr_py::add_constraint(self, name, constraint, "path", units, vehicles, constants)
    }

    /// Append a cost term: `weight * mean over the mission of expr`
    /// (`kind="running"`), `weight * expr` at arrival (`kind="terminal"`)
    /// or of the duration only (`kind="duration"`, reads `T`); `expr` a
    /// `ctp.Expr` or expression text. Validates.
    #[pyo3(signature = (name, expr, kind="running", weight=1.0, vehicles=None, constants=None))]
    fn add_cost(
        &mut self,
        name: &str,
        expr: &Bound<'_, PyAny>,
        kind: &str,
        weight: f64,
        vehicles: Option<Vec<String>>,
        constants: Option<std::collections::BTreeMap<String, f64>>,
    ) -> PyResult<()> {
        crate::expr_py::add_cost(self, name, expr, kind, weight, vehicles, constants)
    }

    /// Remove the user term `name`.
    fn remove_term(&mut self, name: &str) -> PyResult<()> {
        crate::expr_py::remove_term(self, name)
    }

    /// The user terms, as dicts of the scenario file's `terms`.
    #[getter]
    fn terms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.terms)
    }

    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "<ctp.Scenario {:?}: {} vehicle(s), {} threat(s), {} no-fly zone(s), {} radar(s), m = {}, N_c = {}>",
            s.name,
            s.vehicles.len(),
            s.threats.len(),
            s.no_fly_zones.len(),
            s.radars.len(),
            s.discretization.control_points,
            s.discretization.collocation_intervals
        )
    }
}

/// A `Scenario` or a path to a scenario file.
pub(crate) fn scenario_arg(obj: &Bound<'_, PyAny>) -> PyResult<Scenario> {
    if let Ok(s) = obj.cast::<PyScenario>() {
        return Ok(s.borrow().inner.clone());
    }
    match obj.extract::<PathBuf>() {
        Ok(path) => Scenario::load(&path).map_err(scenario_err),
        Err(_) => Err(PyTypeError::new_err(format!(
            "scenario must be a ctp.Scenario or a path, not {}",
            obj.get_type().name()?
        ))),
    }
}

/// The result of `ctp.solve`: the figures of the independent fine-grid
/// check, per-stage reports and iteration history, sampled states and the
/// interchange solution file.
#[pyclass(name = "Result", module = "ctp", frozen)]
pub struct SolveResult {
    pub(crate) report: SolveReport,
    pub(crate) scenario: Scenario,
    /// The keys a re-plan adds to its solution file (`replan`, `junction`,
    /// `parent_remainder_holds`); empty for a solve.
    pub(crate) extra: serde_json::Map<String, serde_json::Value>,
}

impl SolveResult {
    /// A solve's result.
    pub(crate) fn new(report: SolveReport, scenario: Scenario) -> Self {
        Self {
            report,
            scenario,
            extra: serde_json::Map::new(),
        }
    }

    /// The solution file, as `ctp solve --out` (or `ctp replan --out`)
    /// writes it.
    pub(crate) fn file(&self) -> SolutionFile {
        let mut f = solution_file(&self.report);
        f.extra
            .extend(self.extra.iter().map(|(k, v)| (k.clone(), v.clone())));
        f
    }

    fn check_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        check_dict(py, &self.report.check)
    }
}

/// A CheckReport as a dict, with `holds` added.
fn check_dict<'py>(py: Python<'py>, rep: &CheckReport) -> PyResult<Bound<'py, PyAny>> {
    let d = to_py(py, rep)?;
    d.set_item("holds", rep.holds())?;
    Ok(d)
}

/// serde's name of a status (`converged`, `iteration_limit`, ...), as in
/// the solution file.
pub(crate) fn status_name(s: ctp_pipeline::solvers::Status) -> String {
    match serde_json::to_value(s) {
        Ok(serde_json::Value::String(n)) => n,
        _ => s.to_string(),
    }
}

#[pymethods]
impl SolveResult {
    /// Status of the last NLP solve: `converged`, `locally_infeasible`,
    /// `iteration_limit`, `time_limit`, `stalled` or `evaluation_error`.
    #[getter]
    fn status(&self) -> String {
        status_name(self.report.status)
    }

    /// Converged and the independent fine-grid check holds (the CLI's exit 0).
    #[getter]
    fn success(&self) -> bool {
        self.report.success()
    }

    /// Backend used.
    #[getter]
    fn solver(&self) -> &str {
        &self.report.solver
    }

    /// Transcription solved: `flat` or `collocation`.
    #[getter]
    fn formulation(&self) -> String {
        self.report.formulation.to_string()
    }

    /// Objective J (eq 23), recomputed by the check.
    #[getter]
    fn objective(&self) -> f64 {
        self.report.check.objective
    }

    /// Figures per vehicle: list of dicts with `name`, `arrival_s`,
    /// `gamma_s`, `mean_detection`, `damage`, `integration_deviation_m`.
    #[getter]
    fn vehicles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.report.check.vehicles)
    }

    /// Minimum pairwise separation on the fine common-time grid, m.
    #[getter]
    fn min_separation_m(&self) -> f64 {
        self.report.check.min_separation_m
    }

    /// Largest violation on the 20x fine grid (scaled: km, 100 m/s, rad, g).
    #[getter]
    fn max_violation(&self) -> f64 {
        self.report.check.max_violation
    }

    /// Largest forward-integration position deviation, m.
    #[getter]
    fn max_integration_deviation_m(&self) -> f64 {
        self.report.check.max_integration_deviation_m
    }

    /// Iterations over all stages.
    #[getter]
    fn iterations(&self) -> usize {
        self.report.iterations()
    }

    /// Wall time of all solves, s.
    #[getter]
    fn solve_time_s(&self) -> f64 {
        self.report.solve_time_s
    }

    /// Path-constraint points added by fine-grid refinement.
    #[getter]
    fn refinement_points(&self) -> usize {
        self.report.refinement_points
    }

    /// Final NLP size: (variables, rows, Jacobian nonzeros, Hessian nonzeros).
    #[getter]
    fn sizes(&self) -> (usize, usize, usize, usize) {
        let [a, b, c, d] = self.report.sizes;
        (a, b, c, d)
    }

    /// The full check report (dict, as `ctp.check` returns it).
    #[getter]
    fn check<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.check_dict(py)
    }

    /// One dict per NLP solve (stage), as in the solution file's `stages`:
    /// `kind` (`grid` or `refine`), `collocation_intervals`,
    /// `extra_points`, `variables`, `constraints`, `status`, `iterations`,
    /// `objective`, `max_violation`, `solve_time_s`, `eval_time_s`,
    /// `evaluations`, `message`, `history` (that stage's records) and
    /// `warm_start_only` (a coarse grid: its status does not decide the
    /// run's).
    #[getter]
    fn stages<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.report.stages)
    }

    /// The iteration history of every stage as one flat list of dicts, in
    /// order: `stage` (index into `stages`), `kind` (`grid`/`refine`), and
    /// the record's `iter`, `objective`, `primal_infeasibility`,
    /// `dual_infeasibility`, `step_length`, `penalty`, `elapsed_s`
    /// (`iter` restarts at 0 in each stage). `pandas.DataFrame(r.history)`
    /// gives a table.
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for (i, st) in self.report.stages.iter().enumerate() {
            for rec in &st.history {
                let d = PyDict::new(py);
                d.set_item("stage", i)?;
                d.set_item("kind", &st.kind)?;
                let r = to_py(py, rec)?;
                d.update(r.cast::<PyDict>()?.as_mapping())?;
                out.append(d)?;
            }
        }
        Ok(out)
    }

    /// The scenario that was solved.
    #[getter]
    fn scenario(&self) -> PyScenario {
        PyScenario {
            inner: self.scenario.clone(),
        }
    }

    /// Sampled states and controls of one vehicle (name or index) at `n`
    /// points evenly spaced in time: a dict of float64 numpy arrays of
    /// shape (n,): `t` (s), `x`, `y`, `h` (m), `v` (m/s), `gamma`, `psi`,
    /// `mu` (rad), `n_x`, `n_h` (g). The same numbers as the `samples` of
    /// the solution file (which uses n = 201).
    #[pyo3(signature = (vehicle, n=SAMPLES))]
    fn samples<'py>(
        &self,
        py: Python<'py>,
        vehicle: &Bound<'py, PyAny>,
        n: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        if n < 2 {
            return Err(PyValueError::new_err(format!(
                "n must be at least 2, got {n}"
            )));
        }
        let trajs = &self.report.trajectories;
        let traj = if let Ok(name) = vehicle.extract::<String>() {
            trajs.iter().find(|t| t.name == name).ok_or_else(|| {
                let known: Vec<&str> = trajs.iter().map(|t| t.name.as_str()).collect();
                PyValueError::new_err(format!(
                    "{name:?} is not a vehicle (known: {})",
                    known.join(", ")
                ))
            })?
        } else {
            let i: usize = vehicle.extract()?;
            trajs.get(i).ok_or_else(|| {
                PyIndexError::new_err(format!(
                    "vehicle index {i} out of range ({} vehicles)",
                    trajs.len()
                ))
            })?
        };
        let cols = sample_json(traj, self.report.mission.g, n);
        let out = PyDict::new(py);
        for key in ["t", "x", "y", "h", "v", "gamma", "psi", "mu", "n_x", "n_h"] {
            // JSON holds non-finite numbers as null: NaN here.
            let v: Vec<f64> = cols[key]
                .as_array()
                .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
                .unwrap_or_default();
            out.set_item(key, v.into_pyarray(py))?;
        }
        Ok(out)
    }

    /// A matplotlib figure of the 3-D scene, as `ctp plot`'s view_3d.svg
    /// (the paper's Figs 2 and 4): threat hemispheres, no-fly cylinders,
    /// radars, targets, AAR boxes and each trajectory with its initial
    /// point, release point and time marks (km; x east, y north, h up).
    /// `ax`: a 3-D matplotlib axes to draw into (default: a new figure);
    /// `n`: samples per trajectory. Needs matplotlib.
    #[pyo3(signature = (ax=None, n=SAMPLES))]
    fn plot_3d<'py>(
        &self,
        py: Python<'py>,
        ax: Option<Bound<'py, PyAny>>,
        n: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = &self.report.mission;
        let scene = serde_json::json!({
            "name": m.name,
            "threats": m.threats.iter().map(|t| serde_json::json!({
                "name": t.name, "center": t.center, "radius": t.radius
            })).collect::<Vec<_>>(),
            "no_fly_zones": m.no_fly_zones.iter().map(|z| serde_json::json!({
                "name": z.name, "center": z.center, "radius": z.radius
            })).collect::<Vec<_>>(),
            "radars": m.radars.iter().map(|(name, r)| serde_json::json!({
                "name": name, "position": r.position
            })).collect::<Vec<_>>(),
            "targets": m.vehicles.iter().map(|v| serde_json::json!({
                "name": v.target_name, "position": v.target
            })).collect::<Vec<_>>(),
            "aar": m.vehicles.iter().map(|v| serde_json::json!({
                "name": v.name, "center": v.aar_center
            })).collect::<Vec<_>>(),
            "aar_half_widths": m.release.half_widths,
        });
        let vehicles = PyList::empty(py);
        for t in &self.report.trajectories {
            let name = PyString::new(py, &t.name);
            let s = self.samples(py, name.as_any(), n)?;
            vehicles.append((t.name.clone(), s))?;
        }
        let code = std::ffi::CString::new(PLOT_SOURCE).expect("no NUL in plot.py");
        let module = PyModule::from_code(py, &code, c"ctp/plot.py", c"ctp.plot")?;
        module
            .getattr("plot_3d")?
            .call1((to_py(py, &scene)?, vehicles, ax))
    }

    /// The interchange solution file as JSON text, exactly what
    /// `ctp solve --out` writes (without the final newline).
    fn to_json(&self) -> PyResult<String> {
        self.file().to_json_string().map_err(|e| py_err(e.into()))
    }

    /// The solution file as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_loads(py, &self.to_json()?)
    }

    /// The final NLP's constraint multipliers (Lagrangian `f + lambda' g`,
    /// scaled rows), as the solution file's `multipliers`. With a row
    /// family `name`: a path or pairwise row (`"UCAV1.n_h"`,
    /// `"separation[UCAV1,UCAV2]"`) gives a list with one multiplier per
    /// collocation point (0 where the row is inactive or screened out); a
    /// one-place row (`"UCAV1.terminal.x"`, `"timing[UCAV1,UCAV2]"`) a
    /// float. Without `name`: a dict of every nonzero row by its NLP name,
    /// refinement rows (`"UCAV1.n_h[tau=0.176500]"`) included. KeyError for
    /// a name that is not a row of the solve, listing the row families.
    #[pyo3(signature = (name=None))]
    fn multipliers<'py>(&self, py: Python<'py>, name: Option<&str>) -> PyResult<Bound<'py, PyAny>> {
        crate::replan_py::multipliers(py, self, name)
    }

    /// For a `ctp.replan` result: a dict with `record` (the parent's
    /// SHA-256, its scenario hash, `at_s`, the events), `junction` (relative
    /// mismatch of position, velocity, acceleration at the junction) and
    /// `parent_remainder_holds`; None for a solve.
    #[getter]
    fn replan<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        if self.extra.is_empty() {
            return Ok(None);
        }
        let d = PyDict::new(py);
        for (k, key) in [
            ("record", "replan"),
            ("junction", "junction"),
            ("parent_remainder_holds", "parent_remainder_holds"),
        ] {
            if let Some(v) = self.extra.get(key) {
                d.set_item(k, to_py(py, v)?)?;
            }
        }
        Ok(Some(d.into_any()))
    }

    /// Write the solution file to `path`, exactly as `ctp solve --out` does.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.file().save(&path).map_err(|e| py_err(e.into()))
    }

    fn __repr__(&self) -> String {
        let r = &self.report;
        format!(
            "<ctp.Result {} with {}: {}, J = {:.6}, {} stage(s), check {}>",
            r.mission.name,
            r.solver,
            status_name(r.status),
            r.check.objective,
            r.stages.len(),
            if r.check.holds() { "holds" } else { "FAILS" }
        )
    }
}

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
/// The GIL is released while solving.
/// Raises ScenarioError, ModelError, SolverError or UsageError.
#[pyfunction]
#[pyo3(signature = (scenario, solver="sqp", collocation=None, control_points=None,
                    multiresolution=true, refine=true, max_iter=300, tol=None,
                    formulation="flat", options=None, separation_margin=None,
                    time_limit=None, coarse_max_iter=100, init=None))]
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
    opts.settings = opts
        .settings
        .with_max_iterations(max_iter)
        .with_print_level(0);
    if let Some(t) = tol {
        opts.settings = opts.settings.with_feasibility_tol(t).with_optimality_tol(t);
    }
    crate::expr_py::solve_extras(&mut opts, options, separation_margin, time_limit)?;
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
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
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
