//! `ctp compare`: every backend on every scenario, same start and settings,
//! judged by the quality rule of [`crate::quality`] (converged, verified,
//! objective within a relative tolerance of the best any backend reached on
//! the scenario), in the pipeline mode or the single-NLP mode
//! ([`crate::single`]).

use crate::pipeline::{solve, Formulation, SolveOptions, SolveReport};
use crate::quality::{best_objective, median, relative_gap, verdict, Mode, OBJECTIVE_RTOL};
use crate::single::{solve_single, NlpVerdict, SingleReport};
use crate::CtpError;
use ctp_model::scenario::Scenario;
use ctp_solvers::Status;
use serde::{Deserialize, Serialize};

/// How a comparison runs and judges.
#[derive(Clone, Debug, PartialEq)]
pub struct CompareSettings {
    /// Runs per cell; the median time is reported.
    pub repeat: usize,
    /// Pipeline or single NLP.
    pub mode: Mode,
    /// Relative objective tolerance of the quality rule.
    pub objective_rtol: f64,
}

impl Default for CompareSettings {
    fn default() -> Self {
        Self {
            repeat: 1,
            mode: Mode::Pipeline,
            objective_rtol: OBJECTIVE_RTOL,
        }
    }
}

/// One (scenario, backend) cell.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CompareRow {
    /// Scenario name.
    pub scenario: String,
    /// Backend.
    pub solver: String,
    /// Transcription (flat B-splines or direct collocation).
    #[serde(default)]
    pub formulation: Formulation,
    /// Final NLP: variables.
    #[serde(default)]
    pub variables: usize,
    /// Final NLP: constraint rows.
    #[serde(default)]
    pub constraints: usize,
    /// Final NLP: Jacobian nonzeros.
    #[serde(default)]
    pub jacobian_nonzeros: usize,
    /// Pipeline mode: the run's status; single-NLP mode: the NLP's.
    pub status: Status,
    /// Fine-grid check verdict (in the single-NLP mode reported apart).
    pub check_holds: bool,
    /// Iterations over all stages.
    pub iterations: usize,
    /// Evaluations over all stages (objective, gradient, constraints,
    /// Jacobian, Hessian).
    pub evaluations: [usize; 5],
    /// Objective J (recomputed by the checker).
    pub objective: f64,
    /// Largest violation on the 20x fine grid (scaled units).
    pub max_violation: f64,
    /// Median wall time over the repeats, s (the only column that varies).
    pub median_time_s: f64,
    /// All wall times, s.
    pub times_s: Vec<f64>,
    /// Single-NLP mode: the NLP's own verdict.
    #[serde(default)]
    pub nlp: Option<NlpVerdict>,
    /// The objective compared, relative to the best of the scenario's
    /// cells that count: `(J - best) / |best|`.
    #[serde(default)]
    pub objective_gap: Option<f64>,
    /// `solved`, `worse_optimum` or why not (`not_converged`,
    /// `check_fails`, `error`).
    #[serde(default)]
    pub verdict: String,
    /// The run stopped with an error before it had a result (for example
    /// non-finite derivatives at a stage's start after the backend's last
    /// point): the message. The other backends' rows stand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl CompareRow {
    /// Converged and verified (before the quality rule).
    fn ok(&self) -> bool {
        match self.nlp {
            Some(_) => self.status.is_success(),
            None => self.status.is_success() && self.check_holds,
        }
    }
    /// The objective the quality rule compares: the NLP's in the single-NLP
    /// mode, J recomputed by the check in the pipeline mode.
    fn compared(&self) -> Option<f64> {
        let j = self.nlp.as_ref().map_or(self.objective, |v| v.objective);
        j.is_finite().then_some(j)
    }
    /// Solved under the quality rule.
    pub fn solved(&self) -> bool {
        self.verdict == "solved"
    }
}

/// The comparison.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CompareReport {
    /// Rows, scenario-major.
    pub rows: Vec<CompareRow>,
    /// Repeats per cell.
    pub repeat: usize,
    /// Pipeline or single NLP.
    #[serde(default)]
    pub mode: Mode,
    /// Relative objective tolerance of the quality rule.
    #[serde(default = "default_rtol")]
    pub objective_rtol: f64,
}

fn default_rtol() -> f64 {
    OBJECTIVE_RTOL
}

fn summed(r: &SolveReport) -> [usize; 5] {
    let mut evaluations = [0; 5];
    for s in &r.stages {
        for (e, v) in evaluations.iter_mut().zip(s.evaluations) {
            *e += v;
        }
    }
    evaluations
}

fn pipeline_row(sc: &Scenario, solver: &str, r: &SolveReport) -> CompareRow {
    CompareRow {
        scenario: sc.name.clone(),
        solver: solver.to_string(),
        formulation: r.formulation,
        variables: r.sizes[0],
        constraints: r.sizes[1],
        jacobian_nonzeros: r.sizes[2],
        status: r.status,
        check_holds: r.check.holds(),
        iterations: r.iterations(),
        evaluations: summed(r),
        objective: r.check.objective,
        max_violation: r.check.max_violation,
        median_time_s: r.solve_time_s,
        times_s: vec![r.solve_time_s],
        nlp: None,
        objective_gap: None,
        verdict: String::new(),
        error: None,
    }
}

/// The row of a run that ended in an error of the run itself (not of the
/// input): no result, the message kept.
fn error_row(sc: &Scenario, opts: &SolveOptions, e: &CtpError) -> CompareRow {
    CompareRow {
        scenario: sc.name.clone(),
        solver: opts.solver.clone(),
        formulation: opts.formulation,
        variables: 0,
        constraints: 0,
        jacobian_nonzeros: 0,
        status: Status::EvaluationError,
        check_holds: false,
        iterations: 0,
        evaluations: [0; 5],
        objective: f64::NAN,
        max_violation: f64::INFINITY,
        median_time_s: f64::NAN,
        times_s: Vec::new(),
        nlp: None,
        objective_gap: None,
        verdict: String::new(),
        error: Some(e.to_string()),
    }
}

/// Whether an error of a run is the run's (a row of the report) rather than
/// the input's (which stops the comparison).
fn run_error(e: &CtpError) -> bool {
    matches!(
        e,
        CtpError::NonFinite(_) | CtpError::Solver(ctp_solvers::SolverError::Internal { .. })
    )
}

fn single_row(sc: &Scenario, solver: &str, r: &SingleReport) -> CompareRow {
    CompareRow {
        scenario: sc.name.clone(),
        solver: solver.to_string(),
        formulation: Formulation::Flat,
        variables: r.sizes[0],
        constraints: r.sizes[1],
        jacobian_nonzeros: r.sizes[2],
        status: r.nlp.status,
        check_holds: r.check.holds(),
        iterations: r.nlp.iterations,
        evaluations: r.evaluations,
        objective: r.check.objective,
        max_violation: r.check.max_violation,
        median_time_s: r.solve_time_s,
        times_s: vec![r.solve_time_s],
        nlp: Some(r.nlp.clone()),
        objective_gap: None,
        verdict: String::new(),
        error: None,
    }
}

/// One cell: `repeat` runs; any run whose non-time results differ from the
/// first run is an error (the backends are deterministic).
fn cell(
    sc: &Scenario,
    opts: &SolveOptions,
    cs: &CompareSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<CompareRow, CtpError> {
    let mut first: Option<CompareRow> = None;
    let mut times = Vec::new();
    for k in 0..cs.repeat {
        progress(&format!(
            "{} / {} / {} / {}: run {}/{}",
            sc.name,
            opts.formulation,
            cs.mode,
            opts.solver,
            k + 1,
            cs.repeat
        ));
        let row = match cs.mode {
            Mode::Pipeline => match solve(sc, opts) {
                Ok(r) => pipeline_row(sc, &opts.solver, &r),
                Err(e) if run_error(&e) => error_row(sc, opts, &e),
                Err(e) => return Err(e),
            },
            Mode::SingleNlp => match solve_single(sc, opts) {
                Ok(r) => single_row(sc, &opts.solver, &r),
                Err(e) if run_error(&e) => error_row(sc, opts, &e),
                Err(e) => return Err(e),
            },
        };
        times.push(row.median_time_s);
        let untimed = |r: &CompareRow| CompareRow {
            median_time_s: 0.0,
            times_s: Vec::new(),
            ..r.clone()
        };
        match &first {
            Some(f) if untimed(f) != untimed(&row) => {
                return Err(CtpError::Usage(format!(
                    "{} / {}: run {} differs from run 1 (non-deterministic backend)",
                    sc.name,
                    opts.solver,
                    k + 1
                )))
            }
            Some(_) => {}
            None => first = Some(row),
        }
    }
    let mut row = first.expect("repeat >= 1");
    row.median_time_s = median(&times);
    row.times_s = times;
    Ok(row)
}

/// Run every solver on every scenario `repeat` times with `base` options
/// in the pipeline mode (the default [`CompareSettings`] otherwise).
pub fn compare(
    scenarios: &[Scenario],
    solvers: &[String],
    repeat: usize,
    base: &SolveOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<CompareReport, CtpError> {
    let cs = CompareSettings {
        repeat,
        ..CompareSettings::default()
    };
    compare_formulations(scenarios, &[base.formulation], solvers, &cs, base, progress)
}

/// Every formulation in turn (scenario-major, then formulation, then
/// backend); the backends are looked up in `base.registry`.
pub fn compare_formulations(
    scenarios: &[Scenario],
    formulations: &[Formulation],
    solvers: &[String],
    cs: &CompareSettings,
    base: &SolveOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<CompareReport, CtpError> {
    if cs.repeat == 0 {
        return Err(CtpError::Usage("--repeat must be at least 1".into()));
    }
    if !(cs.objective_rtol >= 0.0 && cs.objective_rtol.is_finite()) {
        return Err(CtpError::Usage(format!(
            "--objective-rtol must be a non-negative number, got {}",
            cs.objective_rtol
        )));
    }
    for s in solvers {
        base.registry.get(s)?;
    }
    let mut rows = Vec::new();
    for sc in scenarios {
        for formulation in formulations {
            let first = rows.len();
            for solver in solvers {
                let opts = SolveOptions {
                    solver: solver.clone(),
                    formulation: *formulation,
                    ..base.clone()
                };
                rows.push(cell(sc, &opts, cs, progress)?);
            }
            judge(&mut rows[first..], cs.objective_rtol);
        }
    }
    Ok(CompareReport {
        rows,
        repeat: cs.repeat,
        mode: cs.mode,
        objective_rtol: cs.objective_rtol,
    })
}

/// The quality rule over the cells of one (scenario, formulation).
fn judge(rows: &mut [CompareRow], rtol: f64) {
    let best = best_objective(rows.iter().map(|r| r.compared().filter(|_| r.ok())));
    for r in rows {
        let failure = if r.error.is_some() {
            "error"
        } else if !r.status.is_success() {
            "not_converged"
        } else {
            "check_fails"
        };
        r.verdict = verdict(r.ok(), r.compared(), best, rtol, failure)
            .label()
            .to_string();
        r.objective_gap = r.compared().zip(best).map(|(j, b)| relative_gap(j, b));
    }
}

impl CompareReport {
    /// Every cell solved under the quality rule.
    pub fn all_solved(&self) -> bool {
        self.rows.iter().all(CompareRow::solved)
    }

    /// Markdown table. With `times = false` the time column is left out
    /// (what must be identical run after run).
    pub fn markdown(&self, times: bool) -> String {
        let single = self.mode == Mode::SingleNlp;
        let mut s = match self.mode {
            Mode::Pipeline => format!(
                "Mode: pipeline — each backend runs the whole pipeline (coarse grids, refinement, check); each backend's iterates decide where refinement adds rows, so backends solve different sequences of NLPs (see the final NLP's size). Verdict `solved` = converged, the fine-grid check holds and J within {:.0e} relative of the best J of the scenario; `worse_optimum` = converged and verified at a worse J.\n\n",
                self.objective_rtol
            ),
            Mode::SingleNlp => format!(
                "Mode: single NLP — every backend solves exactly the same NLP (final grid, first guess, no coarse grids, no refinement; same NLP fingerprint). Status and verdict are the NLP's own: `solved` = converged with the NLP objective within {:.0e} relative of the best; the fine-grid check of the mission is reported apart.\n\n",
                self.objective_rtol
            ),
        };
        s += "| scenario | formulation | solver | variables | constraints | Jacobian nonzeros | status | fine-grid check | iterations | evaluations (f, grad, g, J, H) | objective J |";
        if single {
            s += " NLP objective | NLP max violation | KKT residual |";
        }
        s += " J vs best | verdict | max violation |";
        if times {
            s += &format!(" median time of {} (s) |", self.repeat);
        }
        s += "\n|---|---|---|---:|---:|---:|---|---|---:|---|---:|";
        if single {
            s += "---:|---:|---:|";
        }
        s += "---:|---|---:|";
        if times {
            s += "---:|";
        }
        s += "\n";
        for r in &self.rows {
            let e = r.evaluations;
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {}, {}, {}, {}, {} | {:.6} |",
                r.scenario,
                r.formulation,
                r.solver,
                r.variables,
                r.constraints,
                r.jacobian_nonzeros,
                r.status,
                if r.check_holds { "holds" } else { "FAILS" },
                r.iterations,
                e[0],
                e[1],
                e[2],
                e[3],
                e[4],
                r.objective,
            );
            if let (true, Some(v)) = (single, &r.nlp) {
                s += &format!(
                    " {:.8} | {:.1e} | {:.1e} |",
                    v.objective, v.max_violation, v.kkt_residual
                );
            } else if single {
                s += " - | - | - |";
            }
            s += &format!(
                " {} | {} | {:.2e} |",
                r.objective_gap.map_or("-".into(), |g| format!("{g:+.1e}")),
                r.verdict,
                r.max_violation
            );
            if times {
                s += &format!(" {:.3} |", r.median_time_s);
            }
            s += "\n";
        }
        for r in self.rows.iter().filter(|r| r.error.is_some()) {
            s += &format!(
                "\n{} / {}: the run stopped with an error: {}\n",
                r.scenario,
                r.solver,
                r.error.as_deref().unwrap_or_default()
            );
        }
        if single {
            let mut names: Vec<&str> = self.rows.iter().map(|r| r.scenario.as_str()).collect();
            names.dedup();
            for name in names {
                let fps: Vec<&str> = self
                    .rows
                    .iter()
                    .filter(|r| r.scenario == name)
                    .filter_map(|r| r.nlp.as_ref().map(|v| v.fingerprint.as_str()))
                    .collect();
                let same = fps.windows(2).all(|w| w[0] == w[1]);
                s += &format!(
                    "\nNLP fingerprint of {name}: {}{}\n",
                    fps.first().copied().unwrap_or("-"),
                    if same {
                        " (the same for every backend)"
                    } else {
                        " (**differs between backends**)"
                    }
                );
            }
        }
        s
    }
}
