//! `ctp.Scenario`: a mission scenario, its helpers and edits.

use crate::py::{json_dumps, json_loads, py_err, scenario_err, to_py};
use ctp_pipeline::model::scenario::{Scenario, ScenarioError as RsScenarioError};
use ctp_pipeline::CtpError as RsError;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use std::path::PathBuf;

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
    pub(crate) inner: Scenario,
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
