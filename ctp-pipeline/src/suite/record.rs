//! Records: the result of one run, one JSON line of `results.jsonl`; how a
//! run is solved in this process ([`run_one`]), and how the results file is
//! kept: appended to as runs finish, rewritten in the spec's order by
//! [`finish`] with every record that belongs to no run of the spec set
//! aside in `results-other.jsonl` (and torn lines in
//! `results-unparsable.txt`), never deleted. A record set aside comes back
//! when a spec with its settings is reported again.

use super::report::Report;
use super::spec::{scenario_hash, Run, Source, Spec};
use super::svg::profile_svg;
use crate::pipeline::solve;
use crate::quality::{median, Mode};
use crate::single::{solve_single, NlpVerdict};
use crate::CtpError;
use ctp_solvers::Registry;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Name of the results file inside the output directory.
pub const RESULTS_FILE: &str = "results.jsonl";
/// Records of the directory that belong to no run of the last spec
/// reported (other settings, removed cases, duplicates).
pub const OTHER_FILE: &str = "results-other.jsonl";
/// Lines of the results file that were not records (a write torn by an
/// interrupt), kept as they were.
pub const UNPARSABLE_FILE: &str = "results-unparsable.txt";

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
    /// Status of the run (pipeline: of its stages; single NLP: the NLP's):
    /// `converged`, `iteration_limit`, `time_limit`, ..., or `error` (the
    /// solve returned an error, see `message`), `panic`, `crashed` (the
    /// child process died) or `killed` (it outlived its wall-time
    /// allowance).
    pub status: String,
    /// The fine-grid check holds (`None` when there was no solution).
    pub check_holds: Option<bool>,
    /// Pipeline mode: converged and the check holds; single-NLP mode: the
    /// NLP converged (the check is reported apart). The report adds the
    /// quality rule (objective near the case's best).
    pub solved: bool,
    /// Iterations over all stages.
    pub iterations: usize,
    /// NLP solves (stages).
    pub stages: usize,
    /// Wall time, s (pipeline: all builds and NLP solves, not the final
    /// check; single NLP: the backend call): the median of `times_s`.
    pub solve_time_s: f64,
    /// J (eq 23) recomputed by the check.
    pub objective: Option<f64>,
    /// Largest violation on the 20x fine grid (scaled units).
    pub max_violation: Option<f64>,
    /// Final variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
    /// Error message (empty on success).
    pub message: String,
    /// Wall-time budget of the run, s.
    pub time_limit_s: f64,
    /// ctp version and build flags.
    pub build: BuildInfo,
    /// Evaluations over all stages: objective, gradient, constraints,
    /// Jacobian, Hessian.
    #[serde(default)]
    pub evaluations: [usize; 5],
    /// The wall time of every repeat, s (the time fields are the only ones
    /// that differ between repeats).
    #[serde(default)]
    pub times_s: Vec<f64>,
    /// Pipeline or single NLP.
    #[serde(default)]
    pub mode: Mode,
    /// Single-NLP mode: the NLP's own verdict.
    #[serde(default)]
    pub nlp: Option<NlpVerdict>,
    /// A closed-loop simulation's figures (Monte Carlo suites).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulation: Option<super::montecarlo::SimSummary>,
    /// The independent continuous sweep of the solution
    /// (`settings.sweep`): the worst margin of every path and pairwise
    /// row, certified or sampled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<ctp_model::sweep::SweepReport>,
}

impl Record {
    /// A record of a run that produced no solution.
    pub fn failed(run: &Run, status: &str, message: impl Into<String>) -> Self {
        let (vehicles, name) = match &run.source {
            Source::Generated {
                vehicles,
                seed,
                layout,
                arrival,
            } => {
                use crate::generate::{Arrival, Layout};
                let kind = match (layout, arrival) {
                    (Layout::Lanes, Arrival::Simultaneous) => "",
                    (Layout::Lanes, Arrival::Sequence) => "sequence-",
                    (Layout::Crossing, Arrival::Simultaneous) => "crossing-",
                    (Layout::Crossing, Arrival::Sequence) => "crossing-sequence-",
                };
                (*vehicles, format!("generated-{kind}n{vehicles}-s{seed}"))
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
            evaluations: [0; 5],
            times_s: Vec::new(),
            mode: run.settings.mode,
            nlp: None,
            simulation: None,
            sweep: None,
        }
    }
    /// The check holds but the independent sweep finds a row violated by
    /// more than the tolerance: a continuous minimum the check missed (or
    /// a false certificate).
    pub fn sweep_missed(&self) -> bool {
        self.check_holds == Some(true) && self.sweep.as_ref().is_some_and(|s| !s.holds())
    }
    /// The record with its time fields zeroed (for comparing runs).
    pub fn without_times(&self) -> Record {
        Record {
            solve_time_s: 0.0,
            times_s: Vec::new(),
            simulation: self.simulation.clone().map(|mut s| {
                s.latency_s.clear();
                s
            }),
            ..self.clone()
        }
    }
    /// One JSON line (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).expect("records serialize")
    }
    /// The run itself failed (an error, a panic, a dead or killed child),
    /// as opposed to a solve that ended without success.
    pub fn run_failed(&self) -> bool {
        matches!(
            self.status.as_str(),
            "error" | "panic" | "crashed" | "killed"
        )
    }
    /// The objective the quality rule compares: the NLP's in the single-NLP
    /// mode, J recomputed by the check in the pipeline mode.
    pub fn compared_objective(&self) -> Option<f64> {
        match (&self.mode, &self.nlp) {
            (Mode::SingleNlp, Some(v)) => Some(v.objective).filter(|j| j.is_finite()),
            _ => self.objective,
        }
    }
    /// Label of a failure for the tables, before the quality rule (`None`
    /// if solved).
    pub fn failure(&self) -> Option<String> {
        if self.solved {
            None
        } else if self.mode == Mode::Pipeline
            && self.status == "converged"
            && self.check_holds == Some(false)
        {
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

fn status_name(s: ctp_solvers::Status) -> String {
    serde_json::to_value(s)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_else(|| s.to_string())
}

/// Solve one run in this process with the backends of `registry`. Never
/// fails: errors and panics become a record with status `error` / `panic`.
/// Ipopt is not thread-safe: do not call this from two threads at once with
/// the `ipopt` backend.
pub fn run_one(run: &Run, registry: &Registry) -> Record {
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_inner(run, registry)));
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

fn run_inner(run: &Run, registry: &Registry) -> Result<Record, CtpError> {
    let sc = run.scenario()?;
    let hash = scenario_hash(&sc)?;
    if hash != run.scenario_hash {
        return Err(CtpError::Usage(format!(
            "case {}: the scenario changed since the suite was planned ({} vs {})",
            run.case, hash, run.scenario_hash
        )));
    }
    if let Some(sim) = &run.simulate {
        let mut rec = super::montecarlo::run_simulation(run, sim, registry)?;
        rec.scenario_hash = hash;
        return Ok(rec);
    }
    let opts = run.options(registry);
    let mut first: Option<Record> = None;
    let mut times = Vec::new();
    for k in 0..run.settings.repeats.max(1) {
        let mut rec = Record::failed(run, "", "");
        rec.scenario = sc.name.clone();
        rec.scenario_hash = hash.clone();
        rec.vehicles = sc.vehicles.len();
        match run.settings.mode {
            Mode::Pipeline => {
                let r = solve(&sc, &opts)?;
                rec.status = status_name(r.status);
                rec.collocation = r.stages.last().map_or(0, |s| s.collocation_intervals);
                rec.control_points = r.mission.discretization.control_points;
                rec.check_holds = Some(r.check.holds());
                rec.solved = r.success();
                rec.iterations = r.iterations();
                rec.stages = r.stages.len();
                rec.solve_time_s = r.solve_time_s;
                rec.objective = finite(r.check.objective);
                rec.max_violation = finite(r.check.max_violation);
                rec.sizes = r.sizes;
                for s in &r.stages {
                    for (e, v) in rec.evaluations.iter_mut().zip(s.evaluations) {
                        *e += v;
                    }
                }
                if !r.success() {
                    rec.message = r.verdict();
                }
                if let Some(n) = run.settings.sweep {
                    rec.sweep = Some(sweep_solution(&sc, &opts, &r, n)?);
                }
            }
            Mode::SingleNlp => {
                let r = solve_single(&sc, &opts)?;
                rec.status = status_name(r.nlp.status);
                rec.collocation = opts
                    .collocation
                    .unwrap_or(sc.discretization.collocation_intervals);
                rec.control_points = opts
                    .control_points
                    .unwrap_or(sc.discretization.control_points);
                rec.check_holds = Some(r.check.holds());
                rec.solved = r.converged();
                rec.iterations = r.nlp.iterations;
                rec.stages = 1;
                rec.solve_time_s = r.solve_time_s;
                rec.objective = finite(r.check.objective);
                rec.max_violation = finite(r.check.max_violation);
                rec.sizes = r.sizes;
                rec.evaluations = r.evaluations;
                rec.nlp = Some(r.nlp);
            }
        }
        times.push(rec.solve_time_s);
        match &first {
            Some(f) if f.without_times() != rec.without_times() => {
                return Err(CtpError::Usage(format!(
                    "case {} / {}: repeat {} differs from repeat 1 apart from its times (non-deterministic backend)",
                    run.case,
                    run.backend,
                    k + 1
                )));
            }
            Some(_) => {}
            None => first = Some(rec),
        }
    }
    let mut rec = first.expect("at least one repeat");
    rec.solve_time_s = median(&times);
    rec.times_s = times;
    Ok(rec)
}

/// The independent sweep of a pipeline run's solution with `n` samples per
/// collocation interval (of the final grid).
fn sweep_solution(
    sc: &ctp_model::scenario::Scenario,
    opts: &crate::pipeline::SolveOptions,
    r: &crate::pipeline::SolveReport,
    n: usize,
) -> Result<ctp_model::sweep::SweepReport, CtpError> {
    let terms = crate::pipeline::all_terms(sc, &r.mission, opts)?;
    let mut opt = ctp_model::sweep::SweepOptions::for_mission(&r.mission);
    opt.samples_per_interval = n;
    opt.collocation_intervals = r.check.collocation_intervals;
    opt.tolerance = r.check.tolerance;
    Ok(ctp_model::sweep::sweep(
        &r.mission,
        &terms,
        &r.trajectories,
        &opt,
    ))
}

/// Records of a results file (missing file: none) and the lines that do
/// not parse (e.g. the last line of an interrupted write).
pub fn load_records_and_rest(path: &Path) -> Result<(Vec<Record>, Vec<String>), CtpError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), Vec::new())),
        Err(source) => {
            return Err(CtpError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    };
    let mut out = Vec::new();
    let mut bad = Vec::new();
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str::<Record>(l) {
            Ok(r) => out.push(r),
            Err(_) => bad.push(l.to_string()),
        }
    }
    Ok((out, bad))
}

/// Records of a results file (missing file: none); lines that do not parse
/// are skipped and counted.
pub fn load_records(path: &Path) -> Result<(Vec<Record>, usize), CtpError> {
    let (r, bad) = load_records_and_rest(path)?;
    Ok((r, bad.len()))
}

/// Every record of an output directory: `results.jsonl`, then the records
/// set aside in `results-other.jsonl`.
pub fn load_dir(dir: &Path) -> Result<Vec<Record>, CtpError> {
    let (mut r, _) = load_records(&dir.join(RESULTS_FILE))?;
    r.extend(load_records(&dir.join(OTHER_FILE))?.0);
    Ok(r)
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

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> CtpError + '_ {
    move |source| CtpError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Append one record to the results file (creating it) and flush.
pub fn append_record(path: &Path, rec: &Record) -> Result<(), CtpError> {
    let io = io_err(path);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(&io)?;
    // a record after a torn last line starts on its own line
    let len = f.metadata().map_err(&io)?.len();
    let mut line = rec.to_line();
    line.push('\n');
    if len > 0 {
        let tail = std::fs::read(path).map_err(&io)?;
        if tail.last() != Some(&b'\n') {
            line.insert(0, '\n');
        }
    }
    f.write_all(line.as_bytes()).map_err(&io)?;
    f.flush().map_err(&io)
}

/// What [`run_parallel`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Runs of the spec.
    pub total: usize,
    /// Runs already recorded (skipped).
    pub skipped: usize,
    /// Runs solved now.
    pub ran: usize,
}

/// Run every pending run of `spec` (no record in `results` nor in the
/// records set aside next to it) on `jobs` worker threads, each calling
/// `exec` (which must be safe to call concurrently: the CLI's starts a child
/// process; in-process, `|run| run_one(run, &registry)` with `jobs = 1`
/// when Ipopt is among the backends), appending each record to `results` as
/// it arrives. `progress(done, todo, record)` is called after each.
pub fn run_parallel(
    spec: &Spec,
    results: &Path,
    jobs: usize,
    exec: &(dyn Fn(&Run) -> Record + Sync),
    progress: &mut dyn FnMut(usize, usize, &Record),
) -> Result<RunSummary, CtpError> {
    let dir = results.parent().unwrap_or(Path::new(""));
    if !dir.as_os_str().is_empty() {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let (mut records, _) = load_records(results)?;
    records.extend(load_records(&results.with_file_name(OTHER_FILE))?.0);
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

/// What [`finish`] wrote.
#[derive(Clone, Debug)]
pub struct Finished {
    /// The report.
    pub report: Report,
    /// Records of `results.jsonl` that belong to no run of this spec, moved
    /// to `results-other.jsonl` now.
    pub set_aside: usize,
    /// Records taken back from `results-other.jsonl` (runs of this spec).
    pub restored: usize,
    /// Records in `results-other.jsonl` after this call.
    pub other: usize,
    /// Unparsable lines moved to `results-unparsable.txt` now.
    pub unparsable: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
}

fn write_file(path: &Path, text: &str) -> Result<(), CtpError> {
    let io = io_err(path);
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(&io)?;
    std::fs::rename(&tmp, path).map_err(&io)
}

/// Rewrite `DIR/results.jsonl` with one record per run of the spec in the
/// spec's order, moving every other record (other settings, removed cases,
/// duplicates) to `DIR/results-other.jsonl` and unparsable lines to
/// `DIR/results-unparsable.txt` — nothing is deleted, and a record set
/// aside comes back when its run is in the spec again — and write
/// `DIR/report.md`, `DIR/report.json`, `DIR/profile-time.svg`,
/// `DIR/profile-iterations.svg`.
pub fn finish(spec: &Spec, dir: &Path) -> Result<Finished, CtpError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let results = dir.join(RESULTS_FILE);
    let other_path = dir.join(OTHER_FILE);
    let bad_path = dir.join(UNPARSABLE_FILE);
    let (current, bad) = load_records_and_rest(&results)?;
    let (others, bad_other) = load_records_and_rest(&other_path)?;
    let n_current = current.len();
    let all: Vec<Record> = current.into_iter().chain(others).collect();
    let (selected, _) = select(spec, &all);
    let kept: HashSet<String> = selected.iter().flatten().map(Record::to_line).collect();
    // selected records that came from the other file
    let from_current: HashSet<String> = all[..n_current].iter().map(Record::to_line).collect();
    let restored = kept.iter().filter(|l| !from_current.contains(*l)).count();
    let mut seen = HashSet::new();
    let mut other_lines = Vec::new();
    let mut set_aside = 0;
    for (i, r) in all.iter().enumerate() {
        let line = r.to_line();
        if kept.contains(&line) || !seen.insert(line.clone()) {
            continue;
        }
        set_aside += (i < n_current) as usize;
        other_lines.push(line);
    }
    // the set-aside files first: a crash between the writes leaves a
    // record in both files, never in neither
    if !other_lines.is_empty() || other_path.exists() {
        write_file(&other_path, &lines_text(&other_lines))?;
    }
    let unparsable = bad.len();
    if !bad.is_empty() || !bad_other.is_empty() {
        let mut text = std::fs::read_to_string(&bad_path).unwrap_or_default();
        text += &lines_text(&bad);
        text += &lines_text(&bad_other);
        write_file(&bad_path, &text)?;
    }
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
    for (file, profile, metric) in [
        (&files[3], &report.profile_time, "solve time"),
        (&files[4], &report.profile_iterations, "iterations"),
    ] {
        let svg = profile_svg(profile, &title(metric)).map_err(io_err(file))?;
        write_file(file, &svg)?;
    }
    Ok(Finished {
        report,
        set_aside,
        restored,
        other: other_lines.len(),
        unparsable,
        files,
    })
}

fn lines_text(lines: &[String]) -> String {
    lines.iter().map(|l| format!("{l}\n")).collect()
}
