//! The records of `ctp bench`: one row type per section and the report
//! that holds them (serialized as the report's JSON).

use super::fit::{scaling_fits, PowerFit};
use crate::pipeline::SolveReport;
use ctp_solvers::Status;
use serde::{Deserialize, Serialize};

/// Time per term kind of one Hessian evaluation.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ProfileRow {
    /// Term kind, e.g. `UCAV1.envelope`.
    pub kind: String,
    /// Terms of this kind.
    pub terms: usize,
    /// Seconds (minimum over the repetitions).
    pub time_s: f64,
}

/// Section (a) for one scenario.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalRow {
    /// Scenario name.
    pub scenario: String,
    /// Variables, rows, Jacobian nonzeros, Hessian nonzeros (lower).
    pub sizes: [usize; 4],
    /// Repetitions behind each median.
    pub repetitions: usize,
    /// Median of the model build (Problem4::build), s.
    pub build_s: f64,
    /// Medians of one objective, gradient, constraints, Jacobian and
    /// Hessian evaluation, s.
    pub eval_s: [f64; 5],
    /// The Hessian by term kind, most expensive first.
    pub hessian_profile: Vec<ProfileRow>,
}

/// Section (b): one (scenario, backend, regime) solve.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SolveRow {
    /// Scenario name.
    pub scenario: String,
    /// Backend.
    pub solver: String,
    /// `single` (fair peer regime) or `pipeline`.
    pub regime: String,
    /// Final N_c.
    pub collocation: usize,
    /// Status of the last solve.
    pub status: Status,
    /// Fine-grid check verdict.
    pub check_holds: bool,
    /// Iterations over all stages.
    pub iterations: usize,
    /// Wall time of the pipeline (builds included), s.
    pub wall_s: f64,
    /// Time inside the backends, s.
    pub backend_s: f64,
    /// Of which function evaluations, s.
    pub eval_s: f64,
    /// NLP objective of the last solve.
    pub objective: f64,
    /// Final variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
}

impl SolveRow {
    /// Backend time outside evaluations (linear algebra, QP, MUMPS...).
    pub fn other_s(&self) -> f64 {
        (self.backend_s - self.eval_s).max(0.0)
    }
    /// From a pipeline report.
    pub fn from_report(sc: &str, regime: &str, r: &SolveReport) -> Self {
        SolveRow {
            scenario: sc.to_string(),
            solver: r.solver.clone(),
            regime: regime.to_string(),
            collocation: r
                .stages
                .last()
                .map(|s| s.collocation_intervals)
                .unwrap_or(0),
            status: r.status,
            check_holds: r.check.holds(),
            iterations: r.iterations(),
            wall_s: r.solve_time_s,
            backend_s: r.stages.iter().map(|s| s.solve_time_s).sum(),
            eval_s: r.stages.iter().map(|s| s.eval_time_s).sum(),
            objective: r.stages.last().map(|s| s.objective).unwrap_or(f64::NAN),
            sizes: r.sizes,
        }
    }
}

/// Section (c): one peer run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PeerRow {
    /// Scenario name.
    pub scenario: String,
    /// CasADi model + Hessian + nlpsol build, s.
    pub build_s: f64,
    /// The solver call, s.
    pub solve_s: f64,
    /// Of it, CasADi's function evaluations (objective, gradient,
    /// constraints, Jacobian, Hessian; wall), s.
    #[serde(default)]
    pub eval_s: f64,
    /// Ipopt iterations.
    pub iterations: usize,
    /// Objective.
    pub objective: f64,
    /// Ipopt's return status.
    pub status: String,
}

/// ctp against the peer for one (scenario, backend).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RatioRow {
    /// Scenario name.
    pub scenario: String,
    /// Backend.
    pub solver: String,
    /// ctp backend time / CasADi solve time.
    pub solve_ratio: f64,
    /// (ctp build + backend) / (CasADi build + solve).
    pub total_ratio: f64,
    /// |J_ctp - J_peer| / max(|J_peer|, 1e-12).
    pub objective_rel_diff: f64,
    /// Whether ctp's objective is no higher than the peer's (to 1e-9
    /// relative).
    #[serde(default)]
    pub objective_no_worse: bool,
    /// ctp's evaluation time / CasADi's (for the Ipopt backend: the same
    /// iterations, so this compares the derivative code alone).
    #[serde(default)]
    pub eval_ratio: f64,
    /// Whether ctp's solve converged.
    pub converged: bool,
}

/// Section (c).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
pub struct PeerSection {
    /// Empty when the peer ran; otherwise why not.
    pub note: String,
    /// Peer runs.
    pub rows: Vec<PeerRow>,
    /// Ratios per (scenario, backend).
    pub ratios: Vec<RatioRow>,
}

/// Section (d): one generated case, measured in a child process.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CaseRecord {
    /// Vehicles.
    pub vehicles: usize,
    /// N_c.
    pub collocation: usize,
    /// Separation rows of the pairs within reach only (the default margin)
    /// instead of every row.
    #[serde(default)]
    pub within_reach: bool,
    /// Backend.
    pub solver: String,
    /// Status.
    pub status: Status,
    /// Iterations.
    pub iterations: usize,
    /// Backend time, s.
    pub solve_s: f64,
    /// Of which evaluations, s.
    pub eval_s: f64,
    /// Variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
    /// VmHWM after generating the scenario, kB.
    pub rss_start_kb: u64,
    /// VmHWM at the end of the solve, kB.
    pub peak_rss_kb: u64,
}

impl CaseRecord {
    /// Backend time per iteration, s (NaN without iterations).
    pub fn per_iteration_s(&self) -> f64 {
        if self.iterations == 0 {
            f64::NAN
        } else {
            self.solve_s / self.iterations as f64
        }
    }
}

/// Section (d).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
pub struct ScalingSection {
    /// Backend used.
    pub solver: String,
    /// Cases (failed child processes are left out and named in `errors`).
    pub cases: Vec<CaseRecord>,
    /// Fits of time per iteration, total time, nonzeros and peak RSS over
    /// the cases with every separation row.
    pub fits: Vec<PowerFit>,
    /// The same fits over the cases with the pairs within reach.
    #[serde(default)]
    pub fits_within_reach: Vec<PowerFit>,
    /// Cases that did not produce a record.
    pub errors: Vec<String>,
}

impl ScalingSection {
    /// The fits of each regime from its cases.
    pub fn set_fits(&mut self) {
        let of = |wr: bool| -> Vec<CaseRecord> {
            self.cases
                .iter()
                .filter(|c| c.within_reach == wr)
                .cloned()
                .collect()
        };
        self.fits = scaling_fits(&of(false));
        self.fits_within_reach = scaling_fits(&of(true));
    }
}

/// What the separation rows of a scaling case are.
pub fn separation_label(within_reach: bool) -> &'static str {
    if within_reach {
        "pairs within reach"
    } else {
        "every separation row"
    }
}

/// Where and when the report was measured.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
pub struct Meta {
    /// Quick subset.
    pub quick: bool,
    /// Seconds since the Unix epoch at the start.
    pub started_unix_s: u64,
    /// /proc/loadavg (1, 5, 15 min) at the start.
    pub load_start: [f64; 3],
    /// ... and at the end.
    pub load_end: [f64; 3],
    /// Logical CPUs.
    pub cpus: usize,
    /// Wall time of the whole bench, s.
    pub total_s: f64,
    /// Wall-time limit of every solve, s.
    pub time_limit_s: f64,
    /// N_c of sections (b) and (c).
    pub solve_grid: usize,
    /// Runs of each single-regime solve of (b) and of each peer solve of
    /// (c); the fastest is reported (the runs must agree in everything but
    /// time).
    #[serde(default)]
    pub solve_repeats: usize,
    /// ctp version.
    pub version: String,
    /// Machine (`uname -m`) and processor model (/proc/cpuinfo).
    #[serde(default)]
    pub machine: String,
    /// Git commit of the working tree (`-dirty` with uncommitted changes),
    /// `unknown` outside a repository.
    #[serde(default)]
    pub commit: String,
    /// The command line that produced the report.
    #[serde(default)]
    pub command: String,
}

/// The whole report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
pub struct BenchReport {
    /// Conditions.
    pub meta: Meta,
    /// (a).
    pub evals: Vec<EvalRow>,
    /// (b).
    pub solves: Vec<SolveRow>,
    /// (c).
    pub peer: PeerSection,
    /// (d).
    pub scaling: ScalingSection,
    /// (e) expression terms against the same terms in Rust.
    #[serde(default)]
    pub exprs: Vec<crate::bench_expr::ExprRow>,
}
