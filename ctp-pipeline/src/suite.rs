//! Benchmark suites: many scenarios x several backends, one JSON Lines file
//! of results, Dolan-Moré performance profiles and CUTEst-style tables.
//!
//! * [`Spec::load`] reads a suite spec (JSON, documented in the README's
//!   "Benchmark suites" section) and expands it into [`Run`]s, one per
//!   (case, backend), in a stable order: generated families in file order
//!   (vehicles, seeds, N_c, m nested in that order), then the scenario files,
//!   the backends innermost in the spec's order.
//! * [`run_one`] solves one run in this process and gives its [`Record`];
//!   the `ctp suite` command runs it in a child process per run, the Python
//!   module `ctp.suite` in a Dask task.
//! * [`run_parallel`] runs the runs not yet in the results file on N worker
//!   threads through a caller-given executor, appending each record to the
//!   file as soon as it is done (so an interrupted suite resumes: a re-run
//!   skips the runs whose record is there with the same fingerprint).
//! * [`finish`] rewrites the results file in the spec's order and writes the
//!   reports ([`Report`]: markdown, JSON, two SVG performance profiles).
//!
//! Records are deterministic apart from the time fields (`solve_time_s`):
//! no timestamps, no host names, and a run's result does not depend on where
//! or in which order it ran (runs that stop at the time limit excepted).

use crate::pipeline::{solve, SolveOptions};
use crate::CtpError;
use ctp_model::scenario::Scenario;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::{BTreeMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Shift of the shifted geometric mean of solve times, s.
pub const SGM_SHIFT_S: f64 = 1.0;
/// Name of the results file inside the output directory.
pub const RESULTS_FILE: &str = "results.jsonl";

// ---------------------------------------------------------------------------
// Spec

/// Solve settings of every run of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSettings {
    /// Wall-time limit of each NLP solve, s; the CLI kills a child that is
    /// still running after `1.5 * time_limit_s + 10` s in all.
    pub time_limit_s: f64,
    /// Iteration limit of each NLP solve.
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
}

/// Where a case's scenario comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// `generate::generate(vehicles, seed)`.
    Generated {
        /// Vehicles.
        vehicles: usize,
        /// Seed.
        seed: u64,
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
        format!("{:016x}", fnv1a64(text.as_bytes()))
    }
    /// The scenario of this run.
    pub fn scenario(&self) -> Result<Scenario, CtpError> {
        match &self.source {
            Source::Generated { vehicles, seed } => crate::generate::generate(*vehicles, *seed),
            Source::File { path } => Ok(Scenario::load(path)?),
        }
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
}

/// FNV-1a, 64 bits.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// `fnv1a64:` + hex of the scenario's canonical JSON (as ctp writes it).
pub fn scenario_hash(sc: &Scenario) -> Result<String, CtpError> {
    let text = sc.to_json_string()?;
    Ok(format!("fnv1a64:{:016x}", fnv1a64(text.as_bytes())))
}

fn spec_err(file: &str, field: &str, msg: impl std::fmt::Display) -> CtpError {
    if field.is_empty() {
        CtpError::Usage(format!("suite spec {file}: {msg}"))
    } else {
        CtpError::Usage(format!("suite spec {file}: {field}: {msg}"))
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// A JSON object of the spec with its field path, for error messages.
struct Obj<'a> {
    file: &'a str,
    path: String,
    map: &'a Map<String, Value>,
}

impl<'a> Obj<'a> {
    fn new(file: &'a str, path: &str, v: &'a Value) -> Result<Self, CtpError> {
        match v {
            Value::Object(map) => Ok(Obj {
                file,
                path: path.to_string(),
                map,
            }),
            other => Err(spec_err(
                file,
                path,
                format!("expected an object, got {}", kind(other)),
            )),
        }
    }
    fn field(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }
    fn err(&self, key: &str, msg: impl std::fmt::Display) -> CtpError {
        spec_err(self.file, &self.field(key), msg)
    }
    fn allow(&self, keys: &[&str]) -> Result<(), CtpError> {
        for k in self.map.keys() {
            if !keys.contains(&k.as_str()) {
                return Err(self.err(
                    k,
                    format!(
                        "unknown field (expected one of: {})",
                        keys.iter()
                            .map(|k| format!("`{k}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
    fn get(&self, key: &str) -> Option<&'a Value> {
        self.map.get(key).filter(|v| !v.is_null())
    }
    fn string(&self, key: &str) -> Result<Option<String>, CtpError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::String(s)) if !s.trim().is_empty() => Ok(Some(s.clone())),
            Some(Value::String(_)) => Err(self.err(key, "must not be empty")),
            Some(v) => Err(self.err(key, format!("expected a string, got {}", kind(v)))),
        }
    }
    fn bool(&self, key: &str, default: bool) -> Result<bool, CtpError> {
        match self.get(key) {
            None => Ok(default),
            Some(Value::Bool(b)) => Ok(*b),
            Some(v) => Err(self.err(key, format!("expected true or false, got {}", kind(v)))),
        }
    }
    fn positive(&self, key: &str) -> Result<Option<f64>, CtpError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Number(n)) => match n.as_f64() {
                Some(x) if x.is_finite() && x > 0.0 => Ok(Some(x)),
                _ => Err(self.err(key, format!("must be a positive number, got {n}"))),
            },
            Some(v) => Err(self.err(key, format!("expected a number, got {}", kind(v)))),
        }
    }
    fn uint(v: &Value) -> Option<u64> {
        v.as_u64()
    }
    fn count(&self, key: &str) -> Result<Option<usize>, CtpError> {
        match self.get(key) {
            None => Ok(None),
            Some(v) => match Self::uint(v) {
                Some(n) if n >= 1 => Ok(Some(n as usize)),
                _ => Err(self.err(key, format!("expected a positive integer, got {v}"))),
            },
        }
    }
    /// A non-empty list of integers >= `min` (a single integer is a list of
    /// one).
    fn ints(&self, key: &str, min: u64) -> Result<Option<Vec<u64>>, CtpError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        let items: Vec<&Value> = match v {
            Value::Array(a) => a.iter().collect(),
            other => vec![other],
        };
        if items.is_empty() {
            return Err(self.err(key, "must not be an empty list"));
        }
        let mut out = Vec::new();
        for (i, it) in items.iter().enumerate() {
            match Self::uint(it) {
                Some(n) if n >= min => {
                    if out.contains(&n) {
                        return Err(
                            self.err(&format!("{key}[{i}]"), format!("duplicate value {n}"))
                        );
                    }
                    out.push(n)
                }
                _ => {
                    let at = if matches!(v, Value::Array(_)) {
                        format!("{key}[{i}]")
                    } else {
                        key.to_string()
                    };
                    return Err(self.err(&at, format!("expected an integer >= {min}, got {it}")));
                }
            }
        }
        Ok(Some(out))
    }
    fn list(&self, key: &str) -> Result<Vec<&'a Value>, CtpError> {
        match self.get(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(a)) => Ok(a.iter().collect()),
            Some(v) => Err(self.err(key, format!("expected a list, got {}", kind(v)))),
        }
    }
}

fn case_id_part(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

impl Spec {
    /// Read and expand a suite spec file (JSON). Scenario paths are relative
    /// to the spec's directory. Every error names the file and the field.
    pub fn load(path: impl AsRef<Path>) -> Result<Spec, CtpError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| CtpError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
        Spec::parse(&text, &path.display().to_string(), &base)
    }

    /// Parse spec text; `file` names it in errors, `base` is the directory
    /// that relative scenario paths start from.
    pub fn parse(text: &str, file: &str, base: &Path) -> Result<Spec, CtpError> {
        let v: Value = serde_json::from_str(text).map_err(|e| spec_err(file, "", e))?;
        let top = Obj::new(file, "", &v)?;
        top.allow(&[
            "name",
            "description",
            "backends",
            "settings",
            "generated",
            "scenarios",
        ])?;
        let name = top
            .string("name")?
            .ok_or_else(|| top.err("name", "missing (the suite's name)"))?;
        let backends: Vec<String> = match top.get("backends") {
            None => return Err(top.err("backends", "missing (e.g. [\"sqp\", \"ipopt\", \"alm\"])")),
            Some(Value::Array(a)) if !a.is_empty() => {
                let mut out: Vec<String> = Vec::new();
                for (i, b) in a.iter().enumerate() {
                    let f = format!("backends[{i}]");
                    let Some(s) = b.as_str() else {
                        return Err(top.err(&f, format!("expected a string, got {}", kind(b))));
                    };
                    if let Err(e) = ctp_solvers::backend(s) {
                        return Err(top.err(&f, e));
                    }
                    if out.iter().any(|o| o == s) {
                        return Err(top.err(&f, format!("duplicate backend `{s}`")));
                    }
                    out.push(s.to_string());
                }
                out
            }
            Some(Value::Array(_)) => return Err(top.err("backends", "must not be empty")),
            Some(other) => {
                return Err(top.err(
                    "backends",
                    format!("expected a list of names, got {}", kind(other)),
                ))
            }
        };
        // settings
        let mut settings = RunSettings {
            time_limit_s: 60.0,
            max_iter: 300,
            multiresolution: true,
            refine: true,
            tol: None,
            options: Vec::new(),
        };
        let mut options: BTreeMap<String, Vec<(String, String)>> = BTreeMap::new();
        if let Some(sv) = top.get("settings") {
            let s = Obj::new(file, "settings", sv)?;
            s.allow(&[
                "time_limit_s",
                "max_iter",
                "multiresolution",
                "refine",
                "tol",
                "options",
            ])?;
            if let Some(t) = s.positive("time_limit_s")? {
                settings.time_limit_s = t;
            }
            if let Some(m) = s.count("max_iter")? {
                settings.max_iter = m;
            }
            settings.multiresolution = s.bool("multiresolution", true)?;
            settings.refine = s.bool("refine", true)?;
            settings.tol = s.positive("tol")?;
            if let Some(ov) = s.get("options") {
                let o = Obj::new(file, "settings.options", ov)?;
                for (b, kv) in o.map {
                    if !backends.contains(b) {
                        return Err(o.err(b, "not one of the suite's backends"));
                    }
                    let kvo = Obj::new(file, &o.field(b), kv)?;
                    let mut list = Vec::new();
                    for (k, val) in kvo.map {
                        let val = match val {
                            Value::String(s) => s.clone(),
                            Value::Number(n) => n.to_string(),
                            Value::Bool(b) => b.to_string(),
                            other => {
                                return Err(kvo.err(
                                    k,
                                    format!("expected a string or number, got {}", kind(other)),
                                ))
                            }
                        };
                        list.push((k.clone(), val));
                    }
                    options.insert(b.clone(), list);
                }
            }
        }
        let mut cases: Vec<(String, Source, Option<usize>, Option<usize>)> = Vec::new();
        for (i, fv) in top.list("generated")?.into_iter().enumerate() {
            let f = Obj::new(file, &format!("generated[{i}]"), fv)?;
            f.allow(&["name", "vehicles", "seeds", "collocation", "control_points"])?;
            let fname = f.string("name")?.ok_or_else(|| {
                f.err("name", "missing (the family's name, part of each case id)")
            })?;
            if !case_id_part(&fname) {
                return Err(f.err("name", "only letters, digits, `-`, `_` and `.` are allowed"));
            }
            let need = |k: &str, v: Option<Vec<u64>>| {
                v.ok_or_else(|| f.err(k, "missing (an integer or a list of integers)"))
            };
            let vehicles = need("vehicles", f.ints("vehicles", 1)?)?;
            if let Some((j, &n)) = vehicles
                .iter()
                .enumerate()
                .find(|(_, &n)| n as usize > crate::generate::MAX_VEHICLES)
            {
                return Err(f.err(
                    &format!("vehicles[{j}]"),
                    format!(
                        "{n} vehicles: at most {} are generated",
                        crate::generate::MAX_VEHICLES
                    ),
                ));
            }
            let seeds = need("seeds", f.ints("seeds", 0)?)?;
            let ncs = need("collocation", f.ints("collocation", 1)?)?;
            let ms = need("control_points", f.ints("control_points", 4)?)?;
            for &nv in &vehicles {
                for &seed in &seeds {
                    for &nc in &ncs {
                        for &m in &ms {
                            cases.push((
                                format!("{fname}/n{nv}-s{seed}-nc{nc}-m{m}"),
                                Source::Generated {
                                    vehicles: nv as usize,
                                    seed,
                                },
                                Some(nc as usize),
                                Some(m as usize),
                            ));
                        }
                    }
                }
            }
        }
        for (i, sv) in top.list("scenarios")?.into_iter().enumerate() {
            let s = Obj::new(file, &format!("scenarios[{i}]"), sv)?;
            s.allow(&["path", "name", "collocation", "control_points"])?;
            let p = s
                .string("path")?
                .ok_or_else(|| s.err("path", "missing (a scenario file)"))?;
            let full: PathBuf = if Path::new(&p).is_absolute() {
                PathBuf::from(&p)
            } else {
                base.join(&p)
            };
            let sc = Scenario::load(&full).map_err(|e| s.err("path", e))?;
            // absolute: child processes and Dask workers may run elsewhere
            let full = std::fs::canonicalize(&full).unwrap_or(full);
            let cname = match s.string("name")? {
                Some(n) => n,
                None => Path::new(&p)
                    .file_stem()
                    .map(|x| x.to_string_lossy().to_string())
                    .unwrap_or_else(|| sc.name.clone()),
            };
            if !case_id_part(&cname) {
                return Err(s.err(
                    "name",
                    format!("`{cname}`: only letters, digits, `-`, `_` and `.` are allowed"),
                ));
            }
            let ncs: Vec<Option<usize>> = match s.ints("collocation", 1)? {
                Some(v) => v.into_iter().map(|n| Some(n as usize)).collect(),
                None => vec![None],
            };
            let ms: Vec<Option<usize>> = match s.ints("control_points", 4)? {
                Some(v) => v.into_iter().map(|n| Some(n as usize)).collect(),
                None => vec![None],
            };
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
        if cases.is_empty() {
            return Err(spec_err(
                file,
                "",
                "no cases: give `generated` families and/or `scenarios`",
            ));
        }
        let mut seen = HashSet::new();
        for c in &cases {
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
        // settings a backend rejects are spec errors, not failed runs
        for b in &backends {
            let probe = Run {
                case: String::new(),
                backend: b.clone(),
                source: Source::Generated {
                    vehicles: 1,
                    seed: 0,
                },
                collocation: None,
                control_points: None,
                settings: RunSettings {
                    options: options.get(b).cloned().unwrap_or_default(),
                    ..settings.clone()
                },
                scenario_hash: String::new(),
            };
            let o = options_of(&probe);
            let checked = ctp_solvers::backend(b).and_then(|s| s.check_settings(&o.settings));
            if let Err(e) = checked {
                let field = if options.contains_key(b) {
                    format!("settings.options.{b}")
                } else {
                    "settings".to_string()
                };
                return Err(spec_err(file, &field, e));
            }
        }
        let mut runs = Vec::new();
        let mut hashes: BTreeMap<String, String> = BTreeMap::new();
        for (id, source, nc, m) in cases {
            let key = serde_json::to_string(&source).expect("serializes");
            let hash = match hashes.get(&key) {
                Some(h) => h.clone(),
                None => {
                    let sc = match &source {
                        Source::Generated { vehicles, seed } => {
                            crate::generate::generate(*vehicles, *seed)?
                        }
                        Source::File { path } => Scenario::load(path)?,
                    };
                    let h = scenario_hash(&sc)?;
                    hashes.insert(key, h.clone());
                    h
                }
            };
            for b in &backends {
                let mut st = settings.clone();
                st.options = options.get(b).cloned().unwrap_or_default();
                runs.push(Run {
                    case: id.clone(),
                    backend: b.clone(),
                    source: source.clone(),
                    collocation: nc,
                    control_points: m,
                    settings: st,
                    scenario_hash: hash.clone(),
                });
            }
        }
        Ok(Spec {
            name,
            backends,
            runs,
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
}

// ---------------------------------------------------------------------------
// Records

/// How ctp was built (part of every record).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BuildInfo {
    /// `CARGO_PKG_VERSION`.
    pub ctp_version: String,
    /// The Ipopt backend is compiled in.
    pub ipopt: bool,
    /// Compiled with debug assertions (an unoptimized dev build).
    pub debug_assertions: bool,
}

impl BuildInfo {
    /// This build.
    pub fn current() -> Self {
        BuildInfo {
            ctp_version: env!("CARGO_PKG_VERSION").to_string(),
            ipopt: cfg!(feature = "ipopt"),
            debug_assertions: cfg!(debug_assertions),
        }
    }
}

/// The result of one run: one line of the results file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Case id.
    pub case: String,
    /// Backend.
    pub backend: String,
    /// [`Run::fingerprint`] of the run.
    pub fingerprint: String,
    /// Scenario name.
    pub scenario: String,
    /// [`scenario_hash`] of the scenario solved.
    pub scenario_hash: String,
    /// Vehicles.
    pub vehicles: usize,
    /// Final N_c.
    pub collocation: usize,
    /// Control points per vehicle.
    pub control_points: usize,
    /// Status of the last NLP solve (`converged`, `iteration_limit`,
    /// `time_limit`, ...), or `error` (the solve returned an error, see
    /// `message`), `panic`, `crashed` (the child process died) or `killed`
    /// (it outlived its wall-time allowance).
    pub status: String,
    /// The fine-grid check holds (`None` when there was no solution).
    pub check_holds: Option<bool>,
    /// Converged and the check holds: counted as solved.
    pub solved: bool,
    /// Iterations over all stages.
    pub iterations: usize,
    /// NLP solves (stages).
    pub stages: usize,
    /// Pipeline wall time (all builds and NLP solves, not the final check), s.
    /// The only field that differs between repeated runs.
    pub solve_time_s: f64,
    /// J (eq 23) recomputed by the check.
    pub objective: Option<f64>,
    /// Largest violation on the 20x fine grid (scaled units).
    pub max_violation: Option<f64>,
    /// Final variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
    /// Error message (empty on success).
    pub message: String,
    /// Time limit per NLP solve, s.
    pub time_limit_s: f64,
    /// ctp version and build flags.
    pub build: BuildInfo,
}

impl Record {
    /// A record of a run that produced no solution.
    pub fn failed(run: &Run, status: &str, message: impl Into<String>) -> Self {
        let (vehicles, name) = match &run.source {
            Source::Generated { vehicles, seed } => {
                (*vehicles, format!("generated-n{vehicles}-s{seed}"))
            }
            Source::File { path } => (0, path.clone()),
        };
        Record {
            case: run.case.clone(),
            backend: run.backend.clone(),
            fingerprint: run.fingerprint(),
            scenario: name,
            scenario_hash: run.scenario_hash.clone(),
            vehicles,
            collocation: run.collocation.unwrap_or(0),
            control_points: run.control_points.unwrap_or(0),
            status: status.to_string(),
            check_holds: None,
            solved: false,
            iterations: 0,
            stages: 0,
            solve_time_s: 0.0,
            objective: None,
            max_violation: None,
            sizes: [0; 4],
            message: message.into(),
            time_limit_s: run.settings.time_limit_s,
            build: BuildInfo::current(),
        }
    }
    /// The record with its time fields zeroed (for comparing runs).
    pub fn without_times(&self) -> Record {
        Record {
            solve_time_s: 0.0,
            ..self.clone()
        }
    }
    /// One JSON line (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).expect("records serialize")
    }
    /// Label of a failure for the tables (`None` if solved).
    pub fn failure(&self) -> Option<String> {
        if self.solved {
            None
        } else if self.status == "converged" && self.check_holds == Some(false) {
            Some("check_fails".into())
        } else if self.status == "converged" {
            // converged and the check holds, but the pipeline does not count
            // the run a success (SolveReport::success)
            Some("unfinished".into())
        } else {
            Some(self.status.clone())
        }
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn options_of(run: &Run) -> SolveOptions {
    let mut o = SolveOptions {
        solver: run.backend.clone(),
        collocation: run.collocation,
        control_points: run.control_points,
        multiresolution: run.settings.multiresolution,
        refine: run.settings.refine,
        time_limit_s: run.settings.time_limit_s,
        ..SolveOptions::default()
    };
    let s = &run.settings;
    o.settings = o
        .settings
        .with_max_iterations(s.max_iter)
        .with_time_limit(s.time_limit_s)
        .with_print_level(0);
    if let Some(t) = s.tol {
        o.settings = o.settings.with_feasibility_tol(t).with_optimality_tol(t);
    }
    for (k, v) in &s.options {
        o.settings = o.settings.with_option(k.clone(), v.clone());
    }
    o
}

/// Solve one run in this process. Never fails: errors and panics become a
/// record with status `error` / `panic`. Ipopt is not thread-safe: do not
/// call this from two threads at once with the `ipopt` backend.
pub fn run_one(run: &Run) -> Record {
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_inner(run)));
    match res {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => Record::failed(run, "error", e.to_string()),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic".into());
            Record::failed(run, "panic", msg)
        }
    }
}

fn run_inner(run: &Run) -> Result<Record, CtpError> {
    let sc = run.scenario()?;
    let hash = scenario_hash(&sc)?;
    if hash != run.scenario_hash {
        return Err(CtpError::Usage(format!(
            "case {}: the scenario changed since the suite was planned ({} vs {})",
            run.case, hash, run.scenario_hash
        )));
    }
    let opts = options_of(run);
    let r = solve(&sc, &opts)?;
    let status = serde_json::to_value(r.status)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_else(|| r.status.to_string());
    let last = r.stages.last();
    Ok(Record {
        case: run.case.clone(),
        backend: run.backend.clone(),
        fingerprint: run.fingerprint(),
        scenario: sc.name.clone(),
        scenario_hash: hash,
        vehicles: sc.vehicles.len(),
        collocation: last.map_or(0, |s| s.collocation_intervals),
        control_points: r.mission.discretization.control_points,
        status,
        check_holds: Some(r.check.holds()),
        solved: r.success(),
        iterations: r.iterations(),
        stages: r.stages.len(),
        solve_time_s: r.solve_time_s,
        objective: finite(r.check.objective),
        max_violation: finite(r.check.max_violation),
        sizes: r.sizes,
        message: if r.success() {
            String::new()
        } else {
            r.verdict()
        },
        time_limit_s: run.settings.time_limit_s,
        build: BuildInfo::current(),
    })
}

/// Records of a results file (missing file: none). Lines that do not parse
/// (e.g. the last line of an interrupted write) are skipped and counted.
pub fn load_records(path: &Path) -> Result<(Vec<Record>, usize), CtpError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(source) => {
            return Err(CtpError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    };
    let mut out = Vec::new();
    let mut bad = 0;
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str::<Record>(l) {
            Ok(r) => out.push(r),
            Err(_) => bad += 1,
        }
    }
    Ok((out, bad))
}

/// The runs of `spec` that have no record with their fingerprint in
/// `records`.
pub fn pending<'a>(spec: &'a Spec, records: &[Record]) -> Vec<&'a Run> {
    let done: HashSet<(&str, &str, &str)> = records
        .iter()
        .map(|r| (r.case.as_str(), r.backend.as_str(), r.fingerprint.as_str()))
        .collect();
    spec.runs
        .iter()
        .filter(|r| !done.contains(&(r.case.as_str(), r.backend.as_str(), &*r.fingerprint())))
        .collect()
}

/// For each run of the spec, its record (the first one with its
/// fingerprint), in the spec's order; and the number of records that
/// belong to no run of the spec (other settings, removed cases, duplicates).
pub fn select(spec: &Spec, records: &[Record]) -> (Vec<Option<Record>>, usize) {
    let mut used = 0;
    let out: Vec<Option<Record>> = spec
        .runs
        .iter()
        .map(|run| {
            let fp = run.fingerprint();
            let r = records
                .iter()
                .find(|r| r.case == run.case && r.backend == run.backend && r.fingerprint == fp)
                .cloned();
            used += r.is_some() as usize;
            r
        })
        .collect();
    (out, records.len() - used)
}

/// Append one record to the results file (creating it) and flush.
pub fn append_record(path: &Path, rec: &Record) -> Result<(), CtpError> {
    let io = |source| CtpError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io)?;
    // a record after a torn last line starts on its own line
    let len = f.metadata().map_err(io)?.len();
    let mut line = rec.to_line();
    line.push('\n');
    if len > 0 {
        let tail = std::fs::read(path).map_err(io)?;
        if tail.last() != Some(&b'\n') {
            line.insert(0, '\n');
        }
    }
    f.write_all(line.as_bytes()).map_err(io)?;
    f.flush().map_err(io)
}

/// What [`run_parallel`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Runs of the spec.
    pub total: usize,
    /// Runs already in the results file (skipped).
    pub skipped: usize,
    /// Runs solved now.
    pub ran: usize,
}

/// Run every pending run of `spec` on `jobs` worker threads, each calling
/// `exec` (which must be safe to call concurrently: the CLI's starts a child
/// process), appending each record to `results` as it arrives.
/// `progress(done, todo, record)` is called after each.
pub fn run_parallel(
    spec: &Spec,
    results: &Path,
    jobs: usize,
    exec: &(dyn Fn(&Run) -> Record + Sync),
    progress: &mut dyn FnMut(usize, usize, &Record),
) -> Result<RunSummary, CtpError> {
    if let Some(dir) = results.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CtpError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let (records, _) = load_records(results)?;
    let todo = pending(spec, &records);
    let summary = RunSummary {
        total: spec.runs.len(),
        skipped: spec.runs.len() - todo.len(),
        ran: todo.len(),
    };
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<Record>();
    let n = todo.len();
    let mut err = None;
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(n.max(1)) {
            let tx = tx.clone();
            let (todo, next) = (&todo, &next);
            s.spawn(move || loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(run) = todo.get(i) else { break };
                if tx.send(exec(run)).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for (k, rec) in rx.iter().enumerate() {
            if err.is_none() {
                if let Err(e) = append_record(results, &rec) {
                    err = Some(e);
                }
            }
            progress(k + 1, n, &rec);
        }
    });
    match err {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

// ---------------------------------------------------------------------------
// Reports

/// One step curve of a performance profile: `rho(tau)` is `points[k].1` for
/// `points[k].0 <= tau < points[k+1].0`, 0 below the first point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Backend.
    pub backend: String,
    /// Breakpoints `(tau, rho)`, tau ascending from 1.
    pub points: Vec<(f64, f64)>,
}

/// A Dolan-Moré performance profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// `time` or `iterations`.
    pub metric: String,
    /// Problems (cases).
    pub problems: usize,
    /// One curve per backend.
    pub curves: Vec<Curve>,
    /// Largest finite ratio over all backends (1 if none).
    pub max_ratio: f64,
}

impl Profile {
    /// rho_s(tau) of backend `s`.
    pub fn rho(&self, backend: usize, tau: f64) -> f64 {
        self.curves[backend]
            .points
            .iter()
            .take_while(|p| p.0 <= tau)
            .last()
            .map_or(0.0, |p| p.1)
    }
}

/// The Dolan-Moré profile of `values[p][s]` (problem p, solver s; `None` =
/// not solved; values must be > 0): r_ps = t_ps / min_s t_ps and
/// rho_s(tau) = |{p : r_ps <= tau}| / problems. A problem no backend solved
/// counts in the denominator and never in the numerator.
pub fn performance_profile(metric: &str, names: &[String], values: &[Vec<Option<f64>>]) -> Profile {
    let np = values.len();
    let mut ratios: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for row in values {
        let best = row.iter().flatten().copied().fold(f64::INFINITY, f64::min);
        if !best.is_finite() {
            continue;
        }
        for (s, v) in row.iter().enumerate() {
            if let Some(v) = v {
                ratios[s].push(v / best);
            }
        }
    }
    let mut max_ratio: f64 = 1.0;
    let curves = names
        .iter()
        .zip(ratios)
        .map(|(name, mut r)| {
            r.sort_by(f64::total_cmp);
            let mut points: Vec<(f64, f64)> = Vec::new();
            for (k, &t) in r.iter().enumerate() {
                max_ratio = max_ratio.max(t);
                let rho = (k + 1) as f64 / np.max(1) as f64;
                match points.last_mut() {
                    Some(last) if last.0 == t => last.1 = rho,
                    _ => points.push((t, rho)),
                }
            }
            if points.first().is_none_or(|p| p.0 > 1.0) {
                points.insert(0, (1.0, 0.0));
            }
            Curve {
                backend: name.clone(),
                points,
            }
        })
        .collect();
    Profile {
        metric: metric.to_string(),
        problems: np,
        curves,
        max_ratio,
    }
}

/// Shifted geometric mean `exp(mean(ln(t + shift))) - shift` (NaN if empty).
pub fn shifted_geometric_mean(values: &[f64], shift: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let m = values.iter().map(|t| (t + shift).ln()).sum::<f64>() / values.len() as f64;
    m.exp() - shift
}

/// One row of the per-backend table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BackendRow {
    /// Backend.
    pub backend: String,
    /// Runs with a record.
    pub runs: usize,
    /// Solved (converged and check holds).
    pub solved: usize,
    /// 100 * solved / runs of the spec.
    pub solved_pct: f64,
    /// Shifted geometric mean of the solve time over every case, an
    /// unsolved (or missing) case counting at the time limit, s.
    pub sgm_time_s: f64,
    /// The same over the cases every backend solved (NaN if none).
    pub sgm_time_common_s: f64,
    /// Mean iterations over the cases every backend solved (NaN if none).
    pub mean_iterations_common: f64,
    /// Unsolved runs by status (`check_fails`: converged but the fine-grid
    /// check fails; `unfinished`: converged, the check holds, but the
    /// pipeline does not count it a success; `missing`: no record).
    pub failures: BTreeMap<String, usize>,
}

/// One row of the per-case table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseRow {
    /// Case id.
    pub case: String,
    /// Records per backend in the suite's backend order (`None`: missing).
    pub results: Vec<Option<Record>>,
}

/// The whole report of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Suite name.
    pub suite: String,
    /// Backends.
    pub backends: Vec<String>,
    /// Cases.
    pub cases: usize,
    /// Runs of the spec, runs with a record.
    pub runs: usize,
    /// Runs with a record.
    pub recorded: usize,
    /// Shift of the geometric means, s.
    pub sgm_shift_s: f64,
    /// Per backend.
    pub backend_rows: Vec<BackendRow>,
    /// Profile of solve times.
    pub profile_time: Profile,
    /// Profile of iterations (each count taken as at least 1).
    pub profile_iterations: Profile,
    /// Per case.
    pub case_rows: Vec<CaseRow>,
    /// The distinct builds of the records (more than one: the records were
    /// made by differently built binaries or wheels).
    pub builds: Vec<BuildInfo>,
}

impl Report {
    /// The report of the spec's runs (`selected` as [`select`] gives them).
    pub fn new(spec: &Spec, selected: &[Option<Record>]) -> Report {
        let nb = spec.backends.len();
        let cases = spec.cases();
        let mut grid: Vec<Vec<Option<Record>>> = vec![vec![None; nb]; cases.len()];
        let limits: Vec<f64> = spec.runs.iter().map(|r| r.settings.time_limit_s).collect();
        let limit = limits.iter().copied().fold(0.0, f64::max);
        for (run, rec) in spec.runs.iter().zip(selected) {
            let p = cases.iter().position(|c| *c == run.case).expect("case");
            let s = spec
                .backends
                .iter()
                .position(|b| *b == run.backend)
                .expect("backend");
            grid[p][s] = rec.clone();
        }
        let solved = |r: &Option<Record>| r.as_ref().is_some_and(|r| r.solved);
        let common: Vec<usize> = (0..cases.len())
            .filter(|&p| grid[p].iter().all(solved))
            .collect();
        let backend_rows = (0..nb)
            .map(|s| {
                let mut failures = BTreeMap::new();
                let mut times = Vec::new();
                for row in &grid {
                    match &row[s] {
                        Some(r) if r.solved => times.push(r.solve_time_s),
                        Some(r) => {
                            *failures.entry(r.failure().expect("unsolved")).or_insert(0) += 1;
                            times.push(r.time_limit_s);
                        }
                        None => {
                            *failures.entry("missing".into()).or_insert(0) += 1;
                            times.push(limit);
                        }
                    }
                }
                let rec = |p: usize| grid[p][s].as_ref().expect("solved");
                let ct: Vec<f64> = common.iter().map(|&p| rec(p).solve_time_s).collect();
                let it: f64 = common.iter().map(|&p| rec(p).iterations as f64).sum();
                let nsolved = grid.iter().filter(|row| solved(&row[s])).count();
                BackendRow {
                    backend: spec.backends[s].clone(),
                    runs: grid.iter().filter(|row| row[s].is_some()).count(),
                    solved: nsolved,
                    solved_pct: 100.0 * nsolved as f64 / cases.len().max(1) as f64,
                    sgm_time_s: shifted_geometric_mean(&times, SGM_SHIFT_S),
                    sgm_time_common_s: shifted_geometric_mean(&ct, SGM_SHIFT_S),
                    mean_iterations_common: if common.is_empty() {
                        f64::NAN
                    } else {
                        it / common.len() as f64
                    },
                    failures,
                }
            })
            .collect();
        let metric = |f: &dyn Fn(&Record) -> f64| -> Vec<Vec<Option<f64>>> {
            grid.iter()
                .map(|row| {
                    row.iter()
                        .map(|r| r.as_ref().filter(|r| r.solved).map(f))
                        .collect()
                })
                .collect()
        };
        let profile_time = performance_profile(
            "time",
            &spec.backends,
            &metric(&|r| r.solve_time_s.max(1e-9)),
        );
        let profile_iterations = performance_profile(
            "iterations",
            &spec.backends,
            &metric(&|r| r.iterations.max(1) as f64),
        );
        Report {
            suite: spec.name.clone(),
            backends: spec.backends.clone(),
            cases: cases.len(),
            runs: spec.runs.len(),
            recorded: selected.iter().filter(|r| r.is_some()).count(),
            sgm_shift_s: SGM_SHIFT_S,
            backend_rows,
            profile_time,
            profile_iterations,
            case_rows: cases
                .into_iter()
                .zip(grid)
                .map(|(case, results)| CaseRow { case, results })
                .collect(),
            builds: selected.iter().flatten().fold(Vec::new(), |mut v, r| {
                if !v.contains(&r.build) {
                    v.push(r.build.clone());
                }
                v
            }),
        }
    }

    /// The per-backend table (markdown).
    pub fn backend_table(&self) -> String {
        let mut s = String::from(
            "| backend | solved | solved % | SGM time s (all, unsolved at the limit) | SGM time s (solved by all) | mean iterations (solved by all) | failures |\n|---|---:|---:|---:|---:|---:|---|\n"
        );
        for r in &self.backend_rows {
            let fails = if r.failures.is_empty() {
                "-".to_string()
            } else {
                r.failures
                    .iter()
                    .map(|(k, v)| format!("{k}: {v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            s += &format!(
                "| {} | {}/{} | {:.1} | {} | {} | {} | {} |\n",
                r.backend,
                r.solved,
                self.cases,
                r.solved_pct,
                fmt_num(r.sgm_time_s, 3),
                fmt_num(r.sgm_time_common_s, 3),
                fmt_num(r.mean_iterations_common, 1),
                fails
            );
        }
        s
    }

    /// The markdown report.
    pub fn markdown(&self) -> String {
        let mut s = format!("# Benchmark suite `{}`\n\n", self.suite);
        if self.builds.len() > 1 {
            s += &format!(
                "**The records come from {} different builds** (ctp version, Ipopt, debug): compare with care. ",
                self.builds.len()
            );
        }
        for b in &self.builds {
            s += &format!(
                "ctp {}, Ipopt {}compiled in{}. ",
                b.ctp_version,
                if b.ipopt { "" } else { "not " },
                if b.debug_assertions {
                    ", **debug build**"
                } else {
                    ""
                }
            );
        }
        s += &format!(
            "{} cases x {} backends = {} runs, {} recorded. Solved = converged and the independent 20x fine-grid check holds. \
             SGM = shifted geometric mean, shift {} s. Times are wall times of each run's pipeline (one process or task per run, single-threaded); only ratios within one suite run are meaningful.\n\n",
            self.cases,
            self.backends.len(),
            self.runs,
            self.recorded,
            self.sgm_shift_s
        );
        s += "## Per backend\n\n";
        s += &self.backend_table();
        s += "\n## Performance profiles (Dolan-Moré)\n\n";
        s += "rho(tau) = share of the cases a backend solved within tau times the best backend's time (iterations); rho(1) = share of wins (ties count for each), rho at the largest ratio = share solved. Iterations are not comparable across backends of different kinds (the ALM counts outer iterations).\n\n";
        s += "| backend | time rho(1) | time rho(2) | time rho(4) | time rho(max) | iterations rho(1) | iterations rho(2) | iterations rho(max) |\n|---|---:|---:|---:|---:|---:|---:|---:|\n";
        for (k, b) in self.backends.iter().enumerate() {
            let (t, i) = (&self.profile_time, &self.profile_iterations);
            s += &format!(
                "| {b} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
                t.rho(k, 1.0),
                t.rho(k, 2.0),
                t.rho(k, 4.0),
                t.rho(k, f64::INFINITY),
                i.rho(k, 1.0),
                i.rho(k, 2.0),
                i.rho(k, f64::INFINITY)
            );
        }
        s += "\nFigures: `profile-time.svg`, `profile-iterations.svg`.\n\n## Per case\n\n";
        s += "| case | N_v | N_c | m | backend | solved | status | check | iterations | time s | J | max violation |\n|---|---:|---:|---:|---|---|---|---|---:|---:|---:|---:|\n";
        for row in &self.case_rows {
            for (k, r) in row.results.iter().enumerate() {
                let first = k == 0;
                let head = |f: &dyn Fn(&Record) -> String| {
                    if first {
                        row.results.iter().flatten().next().map_or("".into(), f)
                    } else {
                        String::new()
                    }
                };
                let c = if first {
                    row.case.clone()
                } else {
                    String::new()
                };
                let (nv, nc, m) = (
                    head(&|r| r.vehicles.to_string()),
                    head(&|r| r.collocation.to_string()),
                    head(&|r| r.control_points.to_string()),
                );
                match r {
                    None => {
                        s += &format!(
                            "| {c} | {nv} | {nc} | {m} | {} | no | missing | | | | | |\n",
                            self.backends[k]
                        )
                    }
                    Some(r) => {
                        s += &format!(
                        "| {c} | {nv} | {nc} | {m} | {} | {} | {} | {} | {} | {:.3} | {} | {} |\n",
                        r.backend,
                        if r.solved { "yes" } else { "no" },
                        r.status,
                        match r.check_holds {
                            Some(true) => "holds",
                            Some(false) => "fails",
                            None => "-",
                        },
                        r.iterations,
                        r.solve_time_s,
                        r.objective.map_or("-".into(), |j| format!("{j:.6}")),
                        r.max_violation.map_or("-".into(), |v| format!("{v:.1e}")),
                    )
                    }
                }
            }
        }
        let errors: Vec<&Record> = self
            .case_rows
            .iter()
            .flat_map(|r| r.results.iter().flatten())
            .filter(|r| !r.message.is_empty())
            .collect();
        if !errors.is_empty() {
            s += "\nMessages:\n\n";
            for r in errors {
                s += &format!(
                    "- {} / {}: {}: {}\n",
                    r.case, r.backend, r.status, r.message
                );
            }
        }
        s
    }
}

fn fmt_num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

const COLORS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

/// The profile as a standalone SVG figure (log2 axis of tau).
pub fn profile_svg(p: &Profile, title: &str) -> String {
    let (w, h) = (720.0, 440.0);
    let (l, r, t, b) = (70.0, 170.0, 40.0, 55.0);
    let (pw, ph) = (w - l - r, h - t - b);
    let xmax_log = (p.max_ratio * 1.25).log2().max(1.0).ceil();
    let x = |tau: f64| l + 4.0 + (pw - 4.0) * (tau.log2() / xmax_log).clamp(0.0, 1.0);
    // a little room above rho = 1 and right of tau = 1 so curves there stay visible
    let y = |rho: f64| t + ph * (1.0 - rho / 1.04);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        l + pw / 2.0,
        xml_escape(title)
    );
    // grid and ticks
    for k in 0..=(xmax_log as i32) {
        let tau = 2f64.powi(k);
        let xx = x(tau);
        s += &format!(
            "<line x1=\"{xx:.1}\" y1=\"{t}\" x2=\"{xx:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>\n<text x=\"{xx:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
            t + ph,
            t + ph + 18.0,
            tau
        );
    }
    for k in 0..=5 {
        let rho = k as f64 / 5.0;
        let yy = y(rho);
        s += &format!(
            "<line x1=\"{l}\" y1=\"{yy:.1}\" x2=\"{:.1}\" y2=\"{yy:.1}\" stroke=\"#ddd\"/>\n<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{rho:.1}</text>\n",
            l + pw,
            l - 6.0,
            yy + 4.0
        );
    }
    s += &format!(
        "<rect x=\"{l}\" y=\"{t}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">tau (ratio to the best backend, log2 scale)</text>\n\
         <text x=\"18\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {:.1})\">share of cases rho(tau)</text>\n",
        l + pw / 2.0,
        h - 12.0,
        t + ph / 2.0,
        t + ph / 2.0
    );
    let xend = l + pw;
    for (k, c) in p.curves.iter().enumerate() {
        let col = COLORS[k % COLORS.len()];
        let mut d = format!("M {:.1} {:.1}", x(1.0), y(0.0));
        for &(tau, rho) in &c.points {
            d += &format!(" H {:.1} V {:.1}", x(tau), y(rho));
        }
        d += &format!(" H {xend:.1}");
        let dash = if k % 2 == 1 {
            " stroke-dasharray=\"7 4\""
        } else {
            ""
        };
        s += &format!(
            "<path d=\"{d}\" fill=\"none\" stroke=\"{col}\" stroke-width=\"2.2\"{dash}/>\n"
        );
        let ly = t + 20.0 + 24.0 * k as f64;
        s += &format!(
            "<line x1=\"{:.1}\" y1=\"{ly:.1}\" x2=\"{:.1}\" y2=\"{ly:.1}\" stroke=\"{col}\" stroke-width=\"2.2\"{dash}/>\n<text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n",
            xend + 15.0,
            xend + 45.0,
            xend + 52.0,
            ly + 4.0,
            xml_escape(&c.backend)
        );
    }
    s += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" fill=\"#555\">{} cases</text>\n</svg>\n",
        xend + 15.0,
        t + 20.0 + 24.0 * p.curves.len() as f64 + 6.0,
        p.problems
    );
    s
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// What [`finish`] wrote.
#[derive(Clone, Debug)]
pub struct Finished {
    /// The report.
    pub report: Report,
    /// Records dropped from the results file (not of this spec's runs).
    pub dropped: usize,
    /// Unparsable lines dropped.
    pub unparsable: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
}

fn write_file(path: &Path, text: &str) -> Result<(), CtpError> {
    let io = |source| CtpError::Io {
        path: path.display().to_string(),
        source,
    };
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Rewrite `DIR/results.jsonl` with one record per run of the spec in the
/// spec's order (dropping records of other runs), and write `DIR/report.md`,
/// `DIR/report.json`, `DIR/profile-time.svg`, `DIR/profile-iterations.svg`.
pub fn finish(spec: &Spec, dir: &Path) -> Result<Finished, CtpError> {
    std::fs::create_dir_all(dir).map_err(|source| CtpError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let results = dir.join(RESULTS_FILE);
    let (records, unparsable) = load_records(&results)?;
    let (selected, dropped) = select(spec, &records);
    let text: String = selected
        .iter()
        .flatten()
        .map(|r| r.to_line() + "\n")
        .collect();
    write_file(&results, &text)?;
    let report = Report::new(spec, &selected);
    let files = vec![
        results,
        dir.join("report.md"),
        dir.join("report.json"),
        dir.join("profile-time.svg"),
        dir.join("profile-iterations.svg"),
    ];
    write_file(&files[1], &report.markdown())?;
    write_file(
        &files[2],
        &(serde_json::to_string_pretty(&report).expect("reports serialize") + "\n"),
    )?;
    let title = |m: &str| {
        format!(
            "Performance profile: {m}, suite {} ({} cases)",
            report.suite, report.cases
        )
    };
    write_file(
        &files[3],
        &profile_svg(&report.profile_time, &title("solve time")),
    )?;
    write_file(
        &files[4],
        &profile_svg(&report.profile_iterations, &title("iterations")),
    )?;
    Ok(Finished {
        report,
        dropped,
        unparsable,
        files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn profile_of_synthetic_times() {
        // A solves p1 (1), p2 (3), p3 (4); B solves p1 (2), p2 (3); nobody p4.
        let v = vec![
            vec![Some(1.0), Some(2.0)],
            vec![Some(3.0), Some(3.0)],
            vec![Some(4.0), None],
            vec![None, None],
        ];
        let p = performance_profile("time", &names(&["A", "B"]), &v);
        assert_eq!(p.problems, 4);
        // A: ratios 1, 1, 1 -> rho(1) = 3/4
        assert_eq!(p.curves[0].points, vec![(1.0, 0.75)]);
        // B: ratios 1 (p2), 2 (p1) -> rho(1) = 1/4, rho(2) = 2/4
        assert_eq!(p.curves[1].points, vec![(1.0, 0.25), (2.0, 0.5)]);
        assert_eq!(p.rho(1, 1.5), 0.25);
        assert_eq!(p.rho(1, 2.0), 0.5);
        assert_eq!(p.rho(1, f64::INFINITY), 0.5);
        assert_eq!(p.rho(0, 0.5), 0.0);
        assert_eq!(p.max_ratio, 2.0);
    }

    #[test]
    fn profile_starts_at_zero_when_never_best() {
        // C is never the best: 4/2 = 2 and 9/3 = 3.
        let v = vec![vec![Some(2.0), Some(4.0)], vec![Some(3.0), Some(9.0)]];
        let p = performance_profile("time", &names(&["A", "C"]), &v);
        assert_eq!(p.curves[1].points, vec![(1.0, 0.0), (2.0, 0.5), (3.0, 1.0)]);
        assert_eq!(p.curves[0].points, vec![(1.0, 1.0)]);
        assert_eq!(p.max_ratio, 3.0);
    }

    #[test]
    fn shifted_geometric_mean_by_hand() {
        // (1+1)(3+1)(7+1) = 64, cube root 4, minus 1 = 3
        let g = shifted_geometric_mean(&[1.0, 3.0, 7.0], 1.0);
        assert!((g - 3.0).abs() < 1e-12, "{g}");
        // shift 0: the geometric mean, sqrt(2 * 8) = 4
        assert!((shifted_geometric_mean(&[2.0, 8.0], 0.0) - 4.0).abs() < 1e-12);
        assert!(shifted_geometric_mean(&[], 1.0).is_nan());
    }

    fn parse(text: &str) -> Result<Spec, String> {
        Spec::parse(text, "t.json", Path::new(".")).map_err(|e| e.to_string())
    }

    #[test]
    fn spec_expands_in_order() {
        let s = parse(
            r#"{"name": "t", "backends": ["sqp", "alm"],
                "settings": {"time_limit_s": 5, "max_iter": 50, "refine": false,
                             "options": {"sqp": {"qp": "clarabel"}}},
                "generated": [{"name": "g", "vehicles": [2, 3], "seeds": 1,
                               "collocation": [10], "control_points": 8}]}"#,
        )
        .unwrap();
        let ids: Vec<String> = s
            .runs
            .iter()
            .map(|r| format!("{}:{}", r.case, r.backend))
            .collect();
        assert_eq!(
            ids,
            [
                "g/n2-s1-nc10-m8:sqp",
                "g/n2-s1-nc10-m8:alm",
                "g/n3-s1-nc10-m8:sqp",
                "g/n3-s1-nc10-m8:alm"
            ]
        );
        let r = &s.runs[0];
        assert_eq!(r.settings.time_limit_s, 5.0);
        assert_eq!(r.settings.max_iter, 50);
        assert!(!r.settings.refine && r.settings.multiresolution);
        assert_eq!(r.settings.options, vec![("qp".into(), "clarabel".into())]);
        assert!(s.runs[1].settings.options.is_empty());
        assert_eq!(s.cases(), ["g/n2-s1-nc10-m8", "g/n3-s1-nc10-m8"]);
        assert!(r.scenario_hash.starts_with("fnv1a64:"));
        assert_ne!(r.scenario_hash, s.runs[2].scenario_hash);
        assert_ne!(r.fingerprint(), s.runs[1].fingerprint());
    }

    #[test]
    fn spec_errors_name_the_field() {
        let base = r#""name": "t", "backends": ["sqp"]"#;
        let fam =
            r#""name": "g", "vehicles": 2, "seeds": 1, "collocation": 10, "control_points": 8"#;
        let fam_list = format!("\"generated\": [{{{fam}}}]");
        let cases: Vec<(String, &str)> = vec![
            ("{".into(), "suite spec t.json: EOF"),
            (r#"{"backends": ["sqp"], "generated": []}"#.into(), "t.json: name: missing"),
            (r#"{"name": "t", "generated": []}"#.into(), "backends: missing"),
            (r#"{"name": "t", "backends": ["nope"]}"#.into(), "backends[0]: "),
            (r#"{"name": "t", "backends": ["sqp", "sqp"]}"#.into(), "backends[1]: duplicate"),
            (format!("{{{base}}}"), "no cases"),
            (format!("{{{base}, \"colour\": 1}}"), "colour: unknown field"),
            (
                format!("{{{base}, \"settings\": {{\"time_limit_s\": -1}}}}"),
                "settings.time_limit_s: must be a positive number",
            ),
            (
                format!("{{{base}, \"settings\": {{\"max_iter\": \"many\"}}}}"),
                "settings.max_iter: expected a positive integer",
            ),
            (
                format!("{{{base}, \"settings\": {{\"refine\": 1}}}}"),
                "settings.refine: expected true or false",
            ),
            (
                format!("{{{base}, \"settings\": {{\"options\": {{\"alm\": {{}}}}}}}}"),
                "settings.options.alm: not one of the suite's backends",
            ),
            (
                format!("{{{base}, {fam_list}, \"settings\": {{\"options\": {{\"sqp\": {{\"qp\": \"simplex\"}}}}}}}}"),
                "settings.options.sqp: ",
            ),
            (
                format!("{{{base}, \"generated\": [{{{fam}, \"vehicle\": 3}}]}}"),
                "generated[0].vehicle: unknown field",
            ),
            (
                format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"seeds\": 1, \"collocation\": 10, \"control_points\": 8}}]}}"),
                "generated[0].vehicles: missing",
            ),
            (
                format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"vehicles\": [2, \"3\"], \"seeds\": 1, \"collocation\": 10, \"control_points\": 8}}]}}"),
                "generated[0].vehicles[1]: expected an integer >= 1, got \"3\"",
            ),
            (
                format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"vehicles\": [], \"seeds\": 1, \"collocation\": 10, \"control_points\": 8}}]}}"),
                "generated[0].vehicles: must not be an empty list",
            ),
            (
                format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"vehicles\": 2, \"seeds\": 1, \"collocation\": 10, \"control_points\": 2}}]}}"),
                "generated[0].control_points: expected an integer >= 4, got 2",
            ),
            (
                format!("{{{base}, \"generated\": [{{{fam}}}, {{{fam}}}]}}"),
                "case `g/n2-s1-nc10-m8` appears twice",
            ),
            (
                format!("{{{base}, \"scenarios\": [{{\"path\": \"no/such.json\"}}]}}"),
                "scenarios[0].path: cannot read scenario file",
            ),
        ];
        for (text, want) in cases {
            let e = parse(&text).expect_err(&text);
            assert!(e.contains(want), "{text}\n  gave: {e}\n  want: {want}");
            assert!(e.starts_with("suite spec t.json: "), "{e}");
        }
    }

    #[test]
    fn scenario_files_count_by_content_not_path_spelling() {
        let spec = |base: &str, path: &str| {
            Spec::parse(
                &format!(
                    r#"{{"name": "f", "backends": ["sqp"],
                        "scenarios": [{{"path": "{path}", "collocation": [10, 20]}}]}}"#
                ),
                "f.json",
                Path::new(base),
            )
            .unwrap()
        };
        let a = spec(".", "../scenarios/scenario1.json");
        let b = spec("../scenarios", "scenario1.json");
        assert_eq!(
            a.cases(),
            ["file/scenario1-nc10-m20", "file/scenario1-nc20-m20"]
        );
        assert_eq!(a.runs[0].fingerprint(), b.runs[0].fingerprint());
        assert_ne!(a.runs[0].fingerprint(), a.runs[1].fingerprint());
        match &a.runs[0].source {
            Source::File { path } => assert!(Path::new(path).is_absolute(), "{path}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(a.runs[0].control_points, None);
    }

    fn rec(case: &str, backend: &str, solved: bool, t: f64, it: usize) -> Record {
        let run = Run {
            case: case.into(),
            backend: backend.into(),
            source: Source::Generated {
                vehicles: 2,
                seed: 1,
            },
            collocation: Some(10),
            control_points: Some(8),
            settings: RunSettings {
                time_limit_s: 10.0,
                max_iter: 10,
                multiresolution: true,
                refine: true,
                tol: None,
                options: vec![],
            },
            scenario_hash: "h".into(),
        };
        let mut r = Record::failed(&run, if solved { "converged" } else { "stalled" }, "");
        r.solved = solved;
        r.check_holds = Some(solved);
        r.solve_time_s = t;
        r.iterations = it;
        r
    }

    #[test]
    fn failure_labels() {
        let mut r = rec("c", "sqp", true, 1.0, 1);
        assert_eq!(r.failure(), None);
        r.solved = false;
        assert_eq!(r.failure().as_deref(), Some("unfinished"));
        r.status = "converged".into();
        r.check_holds = Some(false);
        assert_eq!(r.failure().as_deref(), Some("check_fails"));
        r.status = "time_limit".into();
        assert_eq!(r.failure().as_deref(), Some("time_limit"));
    }

    #[test]
    fn report_tables_by_hand() {
        let mut spec = parse(
            r#"{"name": "t", "backends": ["sqp", "alm"], "settings": {"time_limit_s": 10},
                "generated": [{"name": "g", "vehicles": [1, 2], "seeds": 1,
                               "collocation": 10, "control_points": 8}]}"#,
        )
        .unwrap();
        for r in &mut spec.runs {
            r.settings.time_limit_s = 10.0;
        }
        let ids = spec.cases();
        // case 1: sqp 1 s (5 it), alm 3 s (2 it); case 2: sqp stalled, alm 7 s (4 it)
        let mut recs = vec![
            rec(&ids[0], "sqp", true, 1.0, 5),
            rec(&ids[0], "alm", true, 3.0, 2),
            rec(&ids[1], "sqp", false, 0.5, 9),
            rec(&ids[1], "alm", true, 7.0, 4),
        ];
        for (r, run) in recs.iter_mut().zip(&spec.runs) {
            r.fingerprint = run.fingerprint();
        }
        let (sel, dropped) = select(&spec, &recs);
        assert_eq!(dropped, 0);
        let rep = Report::new(&spec, &sel);
        let sqp = &rep.backend_rows[0];
        assert_eq!((sqp.solved, sqp.runs), (1, 2));
        assert_eq!(sqp.solved_pct, 50.0);
        // sqp: 1 s and the 10 s limit: sqrt(2 * 11) - 1
        assert!((sqp.sgm_time_s - (22f64.sqrt() - 1.0)).abs() < 1e-12);
        assert_eq!(sqp.failures.get("stalled"), Some(&1));
        // only case 1 is solved by both
        assert!((sqp.sgm_time_common_s - 1.0).abs() < 1e-12);
        let alm = &rep.backend_rows[1];
        // alm: (3+1)(7+1) = 32 -> sqrt(32) - 1
        assert!((alm.sgm_time_s - (32f64.sqrt() - 1.0)).abs() < 1e-12);
        assert!(alm.failures.is_empty());
        assert_eq!(alm.mean_iterations_common, 2.0);
        // time: case 1 sqp best (alm ratio 3); case 2 only alm
        assert_eq!(rep.profile_time.curves[0].points, vec![(1.0, 0.5)]);
        assert_eq!(
            rep.profile_time.curves[1].points,
            vec![(1.0, 0.5), (3.0, 1.0)]
        );
        // iterations: case 1 alm best (sqp ratio 2.5); case 2 alm
        assert_eq!(
            rep.profile_iterations.curves[0].points,
            vec![(1.0, 0.0), (2.5, 0.5)]
        );
        assert_eq!(rep.profile_iterations.curves[1].points, vec![(1.0, 1.0)]);
        let md = rep.markdown();
        assert!(md.contains("| sqp | 1/2 | 50.0 |"), "{md}");
        assert!(md.contains("stalled: 1"), "{md}");
        let svg = profile_svg(&rep.profile_time, "t");
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<path").count(), 2);
        // a record of other settings is not this run's
        recs[0].fingerprint = "other".into();
        let (sel, dropped) = select(&spec, &recs);
        assert_eq!(dropped, 1);
        assert!(sel[0].is_none());
        assert_eq!(pending(&spec, &recs).len(), 1);
        let rep = Report::new(&spec, &sel);
        assert_eq!(rep.backend_rows[0].failures.get("missing"), Some(&1));
    }
}
