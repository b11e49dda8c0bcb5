//! `ctp.Result`: a solve's (or re-plan's) result, its check, stages,
//! samples, figures and solution file.

use crate::py::{json_loads, py_err, to_py, PyScenario, PLOT_SOURCE};
use ctp_pipeline::model::scenario::Scenario;
use ctp_pipeline::model::solution::SolutionFile;
use ctp_pipeline::model::verify::CheckReport;
use ctp_pipeline::output::{samples as sample_json, solution_file, SAMPLES};
use ctp_pipeline::pipeline::SolveReport;
use numpy::IntoPyArray;
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use std::path::PathBuf;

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
pub(crate) fn check_dict<'py>(py: Python<'py>, rep: &CheckReport) -> PyResult<Bound<'py, PyAny>> {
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
    /// SHA-256, its scenario hash, `at_s`, the events, the notes), `junction`
    /// (relative mismatch of position, velocity, acceleration at the
    /// junction), `parent_remainder_holds` and `notes` (the measured values
    /// put on a limit they lay beyond, one line each, as `ctp replan`
    /// prints them; the record's); None for a solve.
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
        let none = serde_json::Value::Array(Vec::new());
        let notes = self
            .extra
            .get("replan")
            .and_then(|r| r.get("notes"))
            .unwrap_or(&none);
        d.set_item("notes", to_py(py, notes)?)?;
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
