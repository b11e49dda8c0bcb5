//! The suite spec: JSON parsed by serde derive into raw structs
//! (`serde_path_to_error` names the field of a type error: `settings.max_iter`,
//! `generated[0].vehicles[1]`), then checked and expanded into [`Run`]s.
//! Every error reads `suite spec FILE: FIELD: what is wrong`.

use crate::generate::{Arrival, Generate, Layout};
use crate::pipeline::SolveOptions;
use crate::quality::{Mode, OBJECTIVE_RTOL};
use crate::CtpError;
use ctp_model::scenario::Scenario;
use ctp_solvers::Registry;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

mod raw;

use raw::{kind, RawBudget, RawFamily, RawReport, RawScenario, RawSettings, RawSpec};

/// Default shift of the shifted geometric mean of solve times, s.
pub const SGM_SHIFT_S: f64 = 1.0;

/// Solve settings of every run of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSettings {
    /// Wall-time budget of each run, s (the whole pipeline, every backend
    /// alike); the CLI kills a child that is still running after
    /// `1.5 * time_limit_s * repeats + 10` s in all.
    pub time_limit_s: f64,
    /// Iteration limit of each NLP solve (its meaning per backend:
    /// docs/suites.md).
    pub max_iter: usize,
    /// Coarse grids first (`ctp solve` default).
    pub multiresolution: bool,
    /// Fine-grid refinement (`ctp solve` default).
    pub refine: bool,
    /// Feasibility and optimality tolerance (`None`: the backend default,
    /// 1e-6).
    pub tol: Option<f64>,
    /// Backend options `KEY=VALUE` (as `ctp solve --option`) of this run's
    /// backend.
    pub options: Vec<(String, String)>,
    /// Solves of the run (the record has every time, the median and the
    /// spread); the non-time results must agree.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub repeats: usize,
    /// Pipeline or single NLP.
    #[serde(default, skip_serializing_if = "Mode::is_pipeline")]
    pub mode: Mode,
    /// Evaluation budget of each run (the whole pipeline): every backend
    /// stops when a count reaches its limit (`evaluation_limit`).
    #[serde(default, skip_serializing_if = "EvalBudget::is_unlimited")]
    pub budget: EvalBudget,
    /// The independent continuous sweep of the reported solution
    /// (`ctp_model::sweep`) with this many samples per collocation
    /// interval (`None`: no sweep; pipeline mode).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<usize>,
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings {
            time_limit_s: 60.0,
            max_iter: 300,
            multiresolution: true,
            refine: true,
            tol: None,
            options: Vec::new(),
            repeats: 1,
            mode: Mode::Pipeline,
            budget: EvalBudget::default(),
            sweep: None,
        }
    }
}

/// Evaluation budget: `settings.budget` stops every run's backend when a
/// count reaches its limit (the whole pipeline's evaluations, every stage
/// getting what the earlier ones left); `report.max_evaluations` judges the
/// records after the fact (a run above it counts as not solved,
/// `evaluation_budget`, whatever its status). `None`: no limit on a kind.
pub use ctp_solvers::EvalBudget;

/// How the report judges and summarizes the records (changing these needs
/// no re-run: `--report-only`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportSettings {
    /// Relative objective tolerance of the quality rule (a converged,
    /// verified run is solved when its objective is within this of the
    /// case's best).
    pub objective_rtol: f64,
    /// Shift of the shifted geometric means of time, s.
    pub sgm_shift_s: f64,
    /// Shift of the time profile's ratios, s: `(t + shift) / (best + shift)`.
    pub profile_shift_s: f64,
    /// Evaluation budget.
    pub max_evaluations: EvalBudget,
}

impl Default for ReportSettings {
    fn default() -> Self {
        ReportSettings {
            objective_rtol: OBJECTIVE_RTOL,
            sgm_shift_s: SGM_SHIFT_S,
            profile_shift_s: 0.0,
            max_evaluations: EvalBudget::default(),
        }
    }
}

/// Where a case's scenario comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// `generate::generate_with(vehicles, seed, layout, arrival)`.
    Generated {
        /// Vehicles.
        vehicles: usize,
        /// Seed.
        seed: u64,
        /// Layout (lanes when absent: the fingerprints of lanes cases do
        /// not change).
        #[serde(default, skip_serializing_if = "is_default")]
        layout: Layout,
        /// Timing (simultaneous when absent).
        #[serde(default, skip_serializing_if = "is_default")]
        arrival: Arrival,
    },
    /// A scenario file (path as resolved against the spec's directory).
    File {
        /// Path.
        path: String,
    },
}

/// One (case, backend) of a suite: what one child process or Dask task
/// solves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Case id, e.g. `small/n2-s1-nc25-m12` (unique in the suite).
    pub case: String,
    /// Backend.
    pub backend: String,
    /// The scenario.
    pub source: Source,
    /// Final N_c (`None`: the scenario's).
    pub collocation: Option<usize>,
    /// Control points per vehicle (`None`: the scenario's).
    pub control_points: Option<usize>,
    /// Settings.
    pub settings: RunSettings,
    /// Hash of the scenario ([`scenario_hash`]) when the suite was planned.
    pub scenario_hash: String,
    /// A closed-loop simulation instead of a solve (the spec's `simulate`
    /// section).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulate: Option<super::montecarlo::SimCase>,
}

impl Run {
    /// Fingerprint of everything that determines the result: a record with
    /// another fingerprint is not a result of this run (resumption).
    /// A scenario file counts by its content (`scenario_hash`), not by how
    /// its path was spelled.
    pub fn fingerprint(&self) -> String {
        let mut run = self.clone();
        if let Source::File { path } = &mut run.source {
            path.clear();
        }
        let text = serde_json::to_string(&run).expect("runs serialize");
        ctp_model::scenario::fingerprint(text.as_bytes())
    }
    /// The scenario of this run.
    pub fn scenario(&self) -> Result<Scenario, CtpError> {
        match &self.source {
            Source::Generated { .. } => generated(&self.source),
            Source::File { path } => Ok(Scenario::load(path)?),
        }
    }
    /// The pipeline options of this run (looking the backend up in
    /// `registry`).
    pub fn options(&self, registry: &Registry) -> SolveOptions {
        let s = &self.settings;
        let mut o = SolveOptions {
            solver: self.backend.clone(),
            collocation: self.collocation,
            control_points: self.control_points,
            multiresolution: s.multiresolution,
            refine: s.refine,
            time_limit_s: s.time_limit_s,
            registry: registry.clone(),
            ..SolveOptions::default()
        };
        o.settings = o
            .settings
            .with_max_iterations(s.max_iter)
            .with_time_limit(s.time_limit_s)
            .with_budget(s.budget.clone())
            .with_print_level(0);
        if let Some(t) = s.tol {
            o.settings = o.settings.with_feasibility_tol(t).with_optimality_tol(t);
        }
        for (k, v) in &s.options {
            o.settings = o.settings.with_option(k.clone(), v.clone());
        }
        o
    }
}

fn is_default<T: Default + PartialEq>(x: &T) -> bool {
    *x == T::default()
}

/// The scenario of a generated source.
fn generated(source: &Source) -> Result<Scenario, CtpError> {
    match source {
        Source::Generated {
            vehicles,
            seed,
            layout,
            arrival,
        } => crate::generate::generate_with(&Generate {
            vehicles: *vehicles,
            seed: *seed,
            layout: *layout,
            arrival: *arrival,
        }),
        Source::File { path } => Ok(Scenario::load(path)?),
    }
}

/// A parsed suite spec.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    /// Suite name.
    pub name: String,
    /// Backends, in report order.
    pub backends: Vec<String>,
    /// Every run, in the suite's order.
    pub runs: Vec<Run>,
    /// How the report judges the records.
    pub report: ReportSettings,
}

/// `sha256:` + hex of the scenario's canonical JSON (as ctp writes it).
pub fn scenario_hash(sc: &Scenario) -> Result<String, CtpError> {
    let text = sc.to_json_string()?;
    Ok(ctp_model::scenario::fingerprint(text.as_bytes()))
}

pub(super) fn spec_err(file: &str, field: &str, msg: impl std::fmt::Display) -> CtpError {
    if field.is_empty() {
        CtpError::Usage(format!("suite spec {file}: {msg}"))
    } else {
        CtpError::Usage(format!("suite spec {file}: {field}: {msg}"))
    }
}

/// A case before the backends: id, source, N_c and m overrides.
type Case = (String, Source, Option<usize>, Option<usize>);

fn case_id_part(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Duplicates in a list of integers: the first repeated one's field.
fn no_duplicates(file: &str, field: &str, v: &[u64]) -> Result<(), CtpError> {
    for (i, n) in v.iter().enumerate() {
        if v[..i].contains(n) {
            return Err(spec_err(
                file,
                &format!("{field}[{i}]"),
                format!("duplicate value {n}"),
            ));
        }
    }
    Ok(())
}

fn backends(file: &str, v: Option<Value>, registry: &Registry) -> Result<Vec<String>, CtpError> {
    let list = match v {
        None | Some(Value::Null) => {
            return Err(spec_err(
                file,
                "backends",
                "missing (e.g. [\"sqp\", \"ipopt\", \"alm\"])",
            ))
        }
        Some(Value::Array(a)) if a.is_empty() => {
            return Err(spec_err(file, "backends", "must not be empty"))
        }
        Some(Value::Array(a)) => a,
        Some(other) => {
            return Err(spec_err(
                file,
                "backends",
                format!("expected a list of names, got {}", kind(&other)),
            ))
        }
    };
    let mut out: Vec<String> = Vec::new();
    for (i, b) in list.iter().enumerate() {
        let f = format!("backends[{i}]");
        let Some(s) = b.as_str() else {
            return Err(spec_err(
                file,
                &f,
                format!("expected a string, got {}", kind(b)),
            ));
        };
        registry.get(s).map_err(|e| spec_err(file, &f, e))?;
        if out.iter().any(|o| o == s) {
            return Err(spec_err(file, &f, format!("duplicate backend `{s}`")));
        }
        out.push(s.to_string());
    }
    Ok(out)
}

fn families(file: &str, fams: Vec<RawFamily>, cases: &mut Vec<Case>) -> Result<(), CtpError> {
    for (i, f) in fams.into_iter().enumerate() {
        let at = |k: &str| format!("generated[{i}].{k}");
        let fname = f.name.ok_or_else(|| {
            spec_err(
                file,
                &at("name"),
                "missing (the family's name, part of each case id)",
            )
        })?;
        let fname = fname.0;
        if !case_id_part(&fname) {
            return Err(spec_err(
                file,
                &at("name"),
                "only letters, digits, `-`, `_` and `.` are allowed",
            ));
        }
        let need = |k: &str, v: Option<Vec<u64>>| -> Result<Vec<u64>, CtpError> {
            let v = v.ok_or_else(|| {
                spec_err(file, &at(k), "missing (an integer or a list of integers)")
            })?;
            no_duplicates(file, &at(k), &v)?;
            Ok(v)
        };
        let vehicles = need("vehicles", f.vehicles.map(|v| v.0))?;
        let max = crate::generate::MAX_VEHICLES;
        if let Some((j, &n)) = vehicles.iter().enumerate().find(|(_, &n)| n as usize > max) {
            return Err(spec_err(
                file,
                &format!("generated[{i}].vehicles[{j}]"),
                format!("{n} vehicles: at most {max} are generated"),
            ));
        }
        let seeds = need("seeds", f.seeds.map(|v| v.0))?;
        let ncs = need("collocation", f.collocation.map(|v| v.0))?;
        let ms = need("control_points", f.control_points.map(|v| v.0))?;
        for &nv in &vehicles {
            for &seed in &seeds {
                for &nc in &ncs {
                    for &m in &ms {
                        cases.push((
                            format!("{fname}/n{nv}-s{seed}-nc{nc}-m{m}"),
                            Source::Generated {
                                vehicles: nv as usize,
                                seed,
                                layout: f.layout.unwrap_or_default(),
                                arrival: f.arrival.unwrap_or_default(),
                            },
                            Some(nc as usize),
                            Some(m as usize),
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}

fn scenario_files(
    file: &str,
    base: &Path,
    list: Vec<RawScenario>,
    cases: &mut Vec<Case>,
) -> Result<(), CtpError> {
    for (i, s) in list.into_iter().enumerate() {
        let at = |k: &str| format!("scenarios[{i}].{k}");
        let p = s
            .path
            .ok_or_else(|| spec_err(file, &at("path"), "missing (a scenario file)"))?
            .0;
        let full: PathBuf = if Path::new(&p).is_absolute() {
            PathBuf::from(&p)
        } else {
            base.join(&p)
        };
        let sc = Scenario::load(&full).map_err(|e| spec_err(file, &at("path"), e))?;
        // absolute: child processes and Dask workers may run elsewhere
        let full = std::fs::canonicalize(&full).unwrap_or(full);
        let cname = match s.name {
            Some(n) => n.0,
            None => Path::new(&p)
                .file_stem()
                .map(|x| x.to_string_lossy().to_string())
                .unwrap_or_else(|| sc.name.clone()),
        };
        if !case_id_part(&cname) {
            return Err(spec_err(
                file,
                &at("name"),
                format!("`{cname}`: only letters, digits, `-`, `_` and `.` are allowed"),
            ));
        }
        let list = |k: &str, v: Option<Vec<u64>>| -> Result<Vec<Option<usize>>, CtpError> {
            match v {
                Some(v) => {
                    no_duplicates(file, &at(k), &v)?;
                    Ok(v.into_iter().map(|n| Some(n as usize)).collect())
                }
                None => Ok(vec![None]),
            }
        };
        let ncs = list("collocation", s.collocation.map(|v| v.0))?;
        let ms = list("control_points", s.control_points.map(|v| v.0))?;
        for &nc in &ncs {
            for &m in &ms {
                let nc_v = nc.unwrap_or(sc.discretization.collocation_intervals);
                let m_v = m.unwrap_or(sc.discretization.control_points);
                cases.push((
                    format!("file/{cname}-nc{nc_v}-m{m_v}"),
                    Source::File {
                        path: full.display().to_string(),
                    },
                    nc,
                    m,
                ));
            }
        }
    }
    Ok(())
}

fn run_settings(
    raw: Option<RawSettings>,
) -> (RunSettings, BTreeMap<String, Vec<(String, String)>>) {
    let mut st = RunSettings::default();
    let mut options = BTreeMap::new();
    if let Some(s) = raw {
        if let Some(t) = s.time_limit_s {
            st.time_limit_s = t.0;
        }
        if let Some(m) = s.max_iter {
            st.max_iter = m.0;
        }
        st.multiresolution = s.multiresolution.is_none_or(|f| f.0);
        st.refine = s.refine.is_none_or(|f| f.0);
        st.tol = s.tol.map(|t| t.0);
        st.repeats = s.repeats.map_or(1, |r| r.0);
        st.mode = s.mode.unwrap_or_default();
        st.budget = s.budget.map(RawBudget::budget).unwrap_or_default();
        st.sweep = s.sweep.map(|c| c.0);
        for (b, kv) in s.options.unwrap_or_default() {
            options.insert(b, kv.into_iter().map(|(k, v)| (k, v.0)).collect());
        }
    }
    (st, options)
}

fn report_settings(raw: Option<RawReport>) -> ReportSettings {
    let mut r = ReportSettings::default();
    if let Some(raw) = raw {
        if let Some(t) = raw.objective_rtol {
            r.objective_rtol = t.0;
        }
        if let Some(t) = raw.sgm_shift_s {
            r.sgm_shift_s = t.0;
        }
        if let Some(t) = raw.profile_shift_s {
            r.profile_shift_s = t.0;
        }
        if let Some(b) = raw.max_evaluations {
            r.max_evaluations = b.budget();
        }
    }
    r
}

/// Case ids are unique.
fn unique_cases(file: &str, cases: &[Case]) -> Result<(), CtpError> {
    let mut seen = HashSet::new();
    for c in cases {
        if !seen.insert(c.0.clone()) {
            return Err(spec_err(
                file,
                "",
                format!(
                    "case `{}` appears twice (give scenarios distinct `name`s)",
                    c.0
                ),
            ));
        }
    }
    Ok(())
}

/// Settings a backend rejects are spec errors, not failed runs: each
/// backend checks its settings on a probe run.
fn check_backend_settings(
    file: &str,
    registry: &Registry,
    backends: &[String],
    options: &BTreeMap<String, Vec<(String, String)>>,
    settings_of: &dyn Fn(&str) -> RunSettings,
) -> Result<(), CtpError> {
    for b in backends {
        let probe = Run {
            case: String::new(),
            backend: b.clone(),
            source: Source::Generated {
                vehicles: 1,
                seed: 0,
                layout: Layout::Lanes,
                arrival: Arrival::Simultaneous,
            },
            collocation: None,
            control_points: None,
            settings: settings_of(b),
            scenario_hash: String::new(),
            simulate: None,
        };
        let o = probe.options(registry);
        let checked = registry.get(b).and_then(|s| s.check_settings(&o.settings));
        if let Err(e) = checked {
            let field = if options.contains_key(b) {
                format!("settings.options.{b}")
            } else {
                "settings".to_string()
            };
            return Err(spec_err(file, &field, e));
        }
    }
    Ok(())
}

/// The runs of the cases: each case x the backends, with the content hash
/// of its scenario (computed once per source).
fn runs_of(
    cases: Vec<Case>,
    backends: &[String],
    settings_of: &dyn Fn(&str) -> RunSettings,
) -> Result<Vec<Run>, CtpError> {
    let mut runs = Vec::new();
    let mut hashes: BTreeMap<String, String> = BTreeMap::new();
    for (id, source, nc, m) in cases {
        let key = serde_json::to_string(&source).expect("serializes");
        let hash = match hashes.get(&key) {
            Some(h) => h.clone(),
            None => {
                let sc = match &source {
                    Source::Generated { .. } => generated(&source)?,
                    Source::File { path } => Scenario::load(path)?,
                };
                let h = scenario_hash(&sc)?;
                hashes.insert(key, h.clone());
                h
            }
        };
        for b in backends {
            runs.push(Run {
                case: id.clone(),
                backend: b.clone(),
                source: source.clone(),
                collocation: nc,
                control_points: m,
                settings: settings_of(b),
                scenario_hash: hash.clone(),
                simulate: None,
            });
        }
    }
    Ok(runs)
}

impl Spec {
    /// Read and expand a suite spec file (JSON). Scenario paths are relative
    /// to the spec's directory; backends are looked up in `registry`. Every
    /// error names the file and the field.
    pub fn load(path: impl AsRef<Path>, registry: &Registry) -> Result<Spec, CtpError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| CtpError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
        Spec::parse(&text, &path.display().to_string(), &base, registry)
    }

    /// Parse spec text; `file` names it in errors, `base` is the directory
    /// that relative scenario paths start from, `registry` knows the
    /// backends.
    pub fn parse(
        text: &str,
        file: &str,
        base: &Path,
        registry: &Registry,
    ) -> Result<Spec, CtpError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let raw: RawSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let field = if path == "?" || path == "." {
                ""
            } else {
                &path
            };
            spec_err(file, field, e.inner())
        })?;
        let name = raw
            .name
            .ok_or_else(|| spec_err(file, "name", "missing (the suite's name)"))?
            .0;
        let backends = backends(file, raw.backends, registry)?;
        let (settings, options) = run_settings(raw.settings);
        if let Some(b) = options.keys().find(|b| !backends.contains(b)) {
            return Err(spec_err(
                file,
                &format!("settings.options.{b}"),
                "not one of the suite's backends",
            ));
        }
        let report = report_settings(raw.report);
        let mut cases: Vec<Case> = Vec::new();
        families(file, raw.generated.unwrap_or_default(), &mut cases)?;
        scenario_files(file, base, raw.scenarios.unwrap_or_default(), &mut cases)?;
        if cases.is_empty() && raw.simulate.is_none() {
            return Err(spec_err(
                file,
                "",
                "no cases: give `generated` families, `scenarios` and/or `simulate`",
            ));
        }
        unique_cases(file, &cases)?;
        let settings_of = |b: &str| RunSettings {
            options: options.get(b).cloned().unwrap_or_default(),
            ..settings.clone()
        };
        check_backend_settings(file, registry, &backends, &options, &settings_of)?;
        let mut runs = runs_of(cases, &backends, &settings_of)?;
        if let Some(sim) = raw.simulate {
            let ids: Vec<&str> = runs.iter().map(|r: &Run| r.case.as_str()).collect();
            if let Some(id) = ids.iter().find(|c| c.starts_with("sim/")) {
                return Err(spec_err(
                    file,
                    "",
                    format!("case `{id}`: `sim/` ids are the simulations'"),
                ));
            }
            super::montecarlo::expand(file, base, sim, &backends, &settings_of, &mut runs)?;
        }
        Ok(Spec {
            name,
            backends,
            runs,
            report,
        })
    }

    /// Distinct case ids in suite order.
    pub fn cases(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for r in &self.runs {
            if out.last() != Some(&r.case) {
                out.push(r.case.clone());
            }
        }
        out
    }

    /// The pipeline mode of the runs (every run of a spec has the same).
    pub fn mode(&self) -> Mode {
        self.runs
            .first()
            .map_or(Mode::Pipeline, |r| r.settings.mode)
    }
}
