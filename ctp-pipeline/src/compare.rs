//! `ctp compare`: every backend on every scenario, same start and settings.

use crate::pipeline::{solve, Formulation, SolveOptions, SolveReport};
use crate::CtpError;
use ctp_model::scenario::Scenario;
use ctp_solvers::Status;
use serde::{Deserialize, Serialize};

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
    /// Final status of the pipeline's last solve.
    pub status: Status,
    /// Fine-grid check verdict.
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
}

/// The comparison.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CompareReport {
    /// Rows, scenario-major.
    pub rows: Vec<CompareRow>,
    /// Repeats per cell.
    pub repeat: usize,
}

fn row(sc: &Scenario, solver: &str, reps: &[SolveReport]) -> CompareRow {
    let r = &reps[0];
    let mut times: Vec<f64> = reps.iter().map(|r| r.solve_time_s).collect();
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let median = if sorted.len() % 2 == 1 {
        sorted[sorted.len() / 2]
    } else {
        0.5 * (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2])
    };
    let mut evaluations = [0; 5];
    for s in &r.stages {
        for (e, v) in evaluations.iter_mut().zip(s.evaluations) {
            *e += v;
        }
    }
    times.shrink_to_fit();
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
        evaluations,
        objective: r.check.objective,
        max_violation: r.check.max_violation,
        median_time_s: median,
        times_s: times,
    }
}

/// Run every solver on every scenario `repeat` times with `base` options.
/// Any run whose non-time results differ from the first run is an error:
/// the backends are deterministic.
pub fn compare(
    scenarios: &[Scenario],
    solvers: &[String],
    repeat: usize,
    base: &SolveOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<CompareReport, CtpError> {
    compare_formulations(
        scenarios,
        &[base.formulation],
        solvers,
        repeat,
        base,
        progress,
    )
}

/// [`compare`] for every formulation in turn (scenario-major, then
/// formulation, then backend).
pub fn compare_formulations(
    scenarios: &[Scenario],
    formulations: &[Formulation],
    solvers: &[String],
    repeat: usize,
    base: &SolveOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<CompareReport, CtpError> {
    if repeat == 0 {
        return Err(CtpError::Usage("--repeat must be at least 1".into()));
    }
    for s in solvers {
        base.registry.get(s)?;
    }
    let mut rows = Vec::new();
    for sc in scenarios {
        for (formulation, solver) in formulations
            .iter()
            .flat_map(|f| solvers.iter().map(move |s| (*f, s)))
        {
            let opts = SolveOptions {
                solver: solver.clone(),
                formulation,
                ..base.clone()
            };
            let mut reps = Vec::with_capacity(repeat);
            for k in 0..repeat {
                progress(&format!(
                    "{} / {formulation} / {solver}: run {}/{repeat}",
                    sc.name,
                    k + 1
                ));
                let r = solve(sc, &opts)?;
                if let Some(first) = reps.first() {
                    let first: &SolveReport = first;
                    let same = first.trajectories == r.trajectories
                        && first.iterations() == r.iterations();
                    if !same {
                        return Err(CtpError::Usage(format!(
                            "{} / {solver}: run {} differs from run 1 (non-deterministic backend)",
                            sc.name,
                            k + 1
                        )));
                    }
                }
                reps.push(r);
            }
            rows.push(row(sc, solver, &reps));
        }
    }
    Ok(CompareReport { rows, repeat })
}

impl CompareReport {
    /// Markdown table. With `times = false` the time column is left out
    /// (what must be identical run after run).
    pub fn markdown(&self, times: bool) -> String {
        let mut s = String::from("| scenario | formulation | solver | variables | constraints | Jacobian nonzeros | status | fine-grid check | iterations | evaluations (f, grad, g, J, H) | objective J | max violation |");
        if times {
            s += &format!(" median time of {} (s) |", self.repeat);
        }
        s += "\n|---|---|---|---:|---:|---:|---|---|---:|---|---:|---:|";
        if times {
            s += "---:|";
        }
        s += "\n";
        for r in &self.rows {
            let e = r.evaluations;
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {}, {}, {}, {}, {} | {:.6} | {:.2e} |",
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
                r.max_violation
            );
            if times {
                s += &format!(" {:.3} |", r.median_time_s);
            }
            s += "\n";
        }
        s
    }
}
