//! `ctp bench`: one reproducible performance report, measured in one run.
//!
//! Scenarios of (a)-(c): the bundled scenario files and, in the full run,
//! generated fleets of 4 and 8 aircraft (single regime only).
//!
//! * (a) model build and one evaluation each of objective, gradient,
//!   constraints, Jacobian and Hessian (median of several repetitions) at
//!   N_c = 100, m = 20, with the problem sizes and the Hessian profile by
//!   term kind ([`ctp_autodiff::Problem::profile_hessian`]);
//! * (b) full solves per backend: the fair peer regime (one solve on the
//!   final grid from the straight-line start, no multiresolution, no
//!   refinement) and the full pipeline;
//! * (c) the CasADi + Ipopt peer `benches/peer/ctp_casadi.py` on the same
//!   grid, when `python3 -c "import casadi"` works;
//! * (d) scaling on generated scenarios ([`crate::generate`]; full run:
//!   2-32 aircraft, N_c 25-200) in two regimes: every separation row (the
//!   peer's NLP) and the rows of the pairs within reach (the default
//!   separation margin, as `ctp solve` builds the problem), each case in
//!   a child process of this binary (`ctp bench --case-vehicles ...`) that
//!   reports its own peak RSS (VmHWM of /proc/self/status), with power-law
//!   exponents fitted by least squares on logs.
//!
//! Only ratios within one run are meaningful: the machine is shared.

use crate::pipeline::{problem4, solve, SolveOptions, SolveReport};
use crate::CtpError;
use ctp_autodiff::Nlp;
use ctp_model::scenario::Scenario;
use ctp_solvers::Status;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

/// Collocation intervals of sections (a)-(c) in the full run.
pub const NC_FULL: usize = 100;
/// Control points per vehicle everywhere.
pub const CONTROL_POINTS: usize = 20;
/// Seed of the generated scaling scenarios.
pub const SCALING_SEED: u64 = 1;

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// The quick subset (fits in about 2 minutes).
    pub quick: bool,
    /// Backends of (b) and (c).
    pub solvers: Vec<String>,
    /// Scenario files of (a)-(c).
    pub scenarios: Vec<String>,
    /// Generated fleets (vehicle counts, seed [`SCALING_SEED`]) added to
    /// (a)-(c): single-regime solves and the CasADi peer on the same NLP.
    pub fleets: Vec<usize>,
    /// Wall-time limit of every solve, s.
    pub time_limit_s: f64,
    /// Backend of (d) (`None`: the fastest converged one of (b)).
    pub scaling_solver: Option<String>,
    /// The `ctp` binary that runs the scaling cases.
    pub exe: PathBuf,
    /// Where the backend names are checked ([`crate::registry`]: the
    /// backends the `ctp` binary of the child processes knows).
    pub registry: ctp_solvers::Registry,
    /// The peer script.
    pub peer_script: PathBuf,
    /// Python interpreter.
    pub python: String,
}

impl BenchOptions {
    /// Defaults for the bundled scenarios; `quick` selects the subset.
    pub fn new(quick: bool) -> Self {
        Self {
            quick,
            solvers: crate::registry()
                .names()
                .into_iter()
                .map(String::from)
                .collect(),
            scenarios: vec![
                "scenarios/scenario1.json".into(),
                "scenarios/scenario2.json".into(),
            ],
            fleets: if quick { Vec::new() } else { vec![4, 8] },
            time_limit_s: if quick { 15.0 } else { 60.0 },
            scaling_solver: None,
            exe: std::env::current_exe().unwrap_or_else(|_| "ctp".into()),
            registry: crate::registry(),
            peer_script: "benches/peer/ctp_casadi.py".into(),
            python: "python3".into(),
        }
    }
    /// N_c of sections (b) and (c).
    pub fn solve_grid(&self) -> usize {
        if self.quick {
            25
        } else {
            NC_FULL
        }
    }
    /// Runs of each single-regime solve and each peer solve (the fastest
    /// counts: the shared machine's noise only ever adds time).
    pub fn solve_repeats(&self) -> usize {
        if self.quick {
            1
        } else {
            3
        }
    }
    /// Repetitions of section (a).
    pub fn repetitions(&self) -> usize {
        if self.quick {
            1
        } else {
            7
        }
    }
    /// Vehicle counts of (d).
    pub fn scaling_vehicles(&self) -> Vec<usize> {
        if self.quick {
            vec![2, 4]
        } else {
            vec![2, 4, 8, 16, 32]
        }
    }
    /// Grids of (d).
    pub fn scaling_grids(&self) -> Vec<usize> {
        if self.quick {
            vec![25, 50]
        } else {
            vec![25, 50, 100, 200]
        }
    }
}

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

/// A least-squares power law `y ~ N_c^a N_v^b`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PowerFit {
    /// What was fitted.
    pub quantity: String,
    /// Exponent of N_c (None if N_c did not vary).
    pub exponent_nc: Option<f64>,
    /// Exponent of N_v (None if N_v did not vary).
    pub exponent_nv: Option<f64>,
    /// Coefficient of determination on logs.
    pub r2: f64,
    /// Points used.
    pub points: usize,
}

/// Fit `ln y = c + a ln n_c + b ln n_v` by least squares over the points
/// `(n_c, n_v, y)` with finite positive values. A regressor that does not
/// vary is left out (its exponent is `None`). `None` with fewer than 2
/// usable points.
pub fn fit_power_law(quantity: &str, pts: &[(f64, f64, f64)]) -> Option<PowerFit> {
    let data: Vec<[f64; 3]> = pts
        .iter()
        .filter(|p| [p.0, p.1, p.2].iter().all(|v| v.is_finite() && *v > 0.0))
        .map(|p| [p.0.ln(), p.1.ln(), p.2.ln()])
        .collect();
    let n = data.len();
    if n < 2 {
        return None;
    }
    let mean = |k: usize| data.iter().map(|d| d[k]).sum::<f64>() / n as f64;
    let (m0, m1, my) = (mean(0), mean(1), mean(2));
    let c = |a: usize, ma: f64, b: usize, mb: f64| {
        data.iter().map(|d| (d[a] - ma) * (d[b] - mb)).sum::<f64>()
    };
    let (s00, s11, s01) = (c(0, m0, 0, m0), c(1, m1, 1, m1), c(0, m0, 1, m1));
    let (s0y, s1y, syy) = (c(0, m0, 2, my), c(1, m1, 2, my), c(2, my, 2, my));
    let eps = 1e-12;
    let (a, b) = match (s00 > eps, s11 > eps) {
        (true, true) => {
            let det = s00 * s11 - s01 * s01;
            if det.abs() <= eps * s00 * s11 {
                return None;
            }
            (
                Some((s0y * s11 - s1y * s01) / det),
                Some((s1y * s00 - s0y * s01) / det),
            )
        }
        (true, false) => (Some(s0y / s00), None),
        (false, true) => (None, Some(s1y / s11)),
        (false, false) => return None,
    };
    let explained = a.map_or(0.0, |a| a * s0y) + b.map_or(0.0, |b| b * s1y);
    let r2 = if syy > 0.0 { explained / syy } else { 1.0 };
    Some(PowerFit {
        quantity: quantity.to_string(),
        exponent_nc: a,
        exponent_nv: b,
        r2,
        points: n,
    })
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

/// The fits of a set of cases (only cases with iterations for times).
pub fn scaling_fits(cases: &[CaseRecord]) -> Vec<PowerFit> {
    let pts = |f: &dyn Fn(&CaseRecord) -> f64| -> Vec<(f64, f64, f64)> {
        cases
            .iter()
            .filter(|c| c.iterations > 0)
            .map(|c| (c.collocation as f64, c.vehicles as f64, f(c)))
            .collect()
    };
    type Quantity<'a> = (&'a str, &'a dyn Fn(&CaseRecord) -> f64);
    let quantities: [Quantity; 5] = [
        ("time per iteration", &|c| c.per_iteration_s()),
        ("total solve time", &|c| c.solve_s),
        ("Jacobian nonzeros", &|c| c.sizes[2] as f64),
        ("Hessian nonzeros", &|c| c.sizes[3] as f64),
        ("peak RSS", &|c| c.peak_rss_kb as f64),
    ];
    quantities
        .iter()
        .filter_map(|(name, f)| fit_power_law(name, &pts(*f)))
        .collect()
}

/// Ratios of every single-regime ctp solve against the peer run of the
/// same scenario.
pub fn peer_ratios(solves: &[SolveRow], peers: &[PeerRow], build: &[EvalRow]) -> Vec<RatioRow> {
    let mut out = Vec::new();
    for s in solves.iter().filter(|s| s.regime == "single") {
        let Some(p) = peers.iter().find(|p| p.scenario == s.scenario) else {
            continue;
        };
        let ctp_build = build
            .iter()
            .find(|e| e.scenario == s.scenario)
            .map_or(0.0, |e| e.build_s);
        out.push(RatioRow {
            scenario: s.scenario.clone(),
            solver: s.solver.clone(),
            solve_ratio: s.backend_s / p.solve_s,
            total_ratio: (ctp_build + s.backend_s) / (p.build_s + p.solve_s),
            objective_rel_diff: (s.objective - p.objective).abs() / p.objective.abs().max(1e-12),
            objective_no_worse: s.objective <= p.objective + 1e-9 * p.objective.abs().max(1e-12),
            eval_ratio: s.eval_s / p.eval_s,
            converged: s.status.is_success(),
        });
    }
    out
}

/// Per scenario, the fastest ctp backend against the peer: the fastest
/// converged one, else the fastest.
pub fn fastest_ratios(ratios: &[RatioRow]) -> Vec<&RatioRow> {
    let mut names: Vec<&str> = Vec::new();
    for r in ratios {
        if !names.contains(&r.scenario.as_str()) {
            names.push(&r.scenario);
        }
    }
    names
        .iter()
        .filter_map(|n| {
            let of: Vec<&RatioRow> = ratios.iter().filter(|r| r.scenario == *n).collect();
            let pick = |conv: bool| {
                of.iter()
                    .copied()
                    .filter(|r| !conv || r.converged)
                    .min_by(|a, b| a.solve_ratio.total_cmp(&b.solve_ratio))
            };
            pick(true).or_else(|| pick(false))
        })
        .collect()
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

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

fn timed<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut t: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    median(&mut t)
}

/// /proc/loadavg, zeros where unavailable.
pub fn load_average() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut it = s.split_whitespace().map(|w| w.parse().unwrap_or(0.0));
    [
        it.next().unwrap_or(0.0),
        it.next().unwrap_or(0.0),
        it.next().unwrap_or(0.0),
    ]
}

/// VmHWM (peak resident set) of this process in kB, 0 where unavailable.
pub fn peak_rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Section (a) for one scenario.
pub fn eval_row(sc: &Scenario, reps: usize) -> Result<EvalRow, CtpError> {
    let opts = SolveOptions {
        collocation: Some(NC_FULL),
        control_points: Some(CONTROL_POINTS),
        ..SolveOptions::default()
    };
    let p4 = problem4(sc, &opts)?;
    let start = p4.initial_guess();
    let mut build_err = None;
    let build_s = timed(reps, || {
        if let Err(e) = p4.build(&start) {
            build_err = Some(e);
        }
    });
    if let Some(e) = build_err {
        return Err(e.into());
    }
    let nlp = p4.build(&start)?;
    let (n, m) = (nlp.num_vars(), nlp.num_cons());
    let jn = nlp.jacobian_structure().nnz();
    let hn = nlp.hessian_structure().nnz();
    let x = nlp.initial_point().to_vec();
    let lambda: Vec<f64> = (0..m).map(|i| 1.0 + (i % 7) as f64).collect();
    let (mut g, mut c) = (vec![0.0; n], vec![0.0; m]);
    let (mut jv, mut hv) = (vec![0.0; jn], vec![0.0; hn]);
    let mut sink = 0.0;
    let eval_s = [
        timed(reps, || sink += nlp.objective(&x)),
        timed(reps, || nlp.gradient(&x, &mut g)),
        timed(reps, || nlp.constraints(&x, &mut c)),
        timed(reps, || nlp.jacobian_values(&x, &mut jv)),
        timed(reps, || nlp.hessian_values(&x, 1.0, &lambda, &mut hv)),
    ];
    std::hint::black_box((sink, &g, &c, &jv, &hv));
    let mut prof = nlp.profile_hessian(&x);
    for _ in 1..reps {
        for (a, b) in prof.iter_mut().zip(nlp.profile_hessian(&x)) {
            a.1 = a.1.min(b.1);
        }
    }
    prof.sort_by(|a, b| b.1.total_cmp(&a.1));
    Ok(EvalRow {
        scenario: sc.name.clone(),
        sizes: [n, m, jn, hn],
        repetitions: reps,
        build_s,
        eval_s,
        hessian_profile: prof
            .into_iter()
            .map(|(kind, time_s, terms)| ProfileRow {
                kind,
                terms,
                time_s,
            })
            .collect(),
    })
}

/// The options of a (b) solve.
pub fn regime_options(
    solver: &str,
    single: bool,
    collocation: usize,
    time_limit_s: f64,
) -> SolveOptions {
    let mut o = SolveOptions {
        solver: solver.to_string(),
        collocation: Some(collocation),
        control_points: Some(CONTROL_POINTS),
        multiresolution: !single,
        refine: !single,
        // the peer regime solves exactly the CasADi peer's NLP: every collision row
        separation_margin: if single { f64::INFINITY } else { 3000.0 },
        registry: crate::registry(),
        ..SolveOptions::default()
    };
    o.settings = o.settings.with_time_limit(time_limit_s);
    o
}

/// One (b) solve in this process (what the child runs): `regime` is
/// `single` or `pipeline`.
pub fn run_solve_case(
    path: &str,
    solver: &str,
    regime: &str,
    collocation: usize,
    time_limit_s: f64,
) -> Result<SolveRow, CtpError> {
    let single = match regime {
        "single" => true,
        "pipeline" => false,
        _ => return Err(CtpError::Usage(format!("unknown regime `{regime}`"))),
    };
    let sc = Scenario::load(path)?;
    let opts = regime_options(solver, single, collocation, time_limit_s);
    let r = solve(&sc, &opts)?;
    Ok(SolveRow::from_report(&sc.name, regime, &r))
}

/// Run `exe bench ARGS` (a child mode) and read the JSON record it prints
/// last; `what` names the case in the error.
fn run_child<T: serde::de::DeserializeOwned>(
    exe: &std::path::Path,
    args: &[&str],
    what: &str,
) -> Result<T, String> {
    let out = Command::new(exe)
        .arg("bench")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.starts_with('{'));
    match line.map(serde_json::from_str::<T>) {
        Some(Ok(rec)) => Ok(rec),
        _ => Err(format!(
            "{what}: exit {:?}: {}",
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).trim()
        )),
    }
}

/// A (b) solve in a child process (a fresh process for every measurement,
/// like the peer's: the bench's own earlier work does not colour it).
fn run_child_solve(
    o: &BenchOptions,
    exe: &std::path::Path,
    path: &str,
    solver: &str,
    regime: &str,
) -> Result<SolveRow, CtpError> {
    let grid = o.solve_grid().to_string();
    let limit = o.time_limit_s.to_string();
    run_child(
        exe,
        &[
            "--case-scenario",
            path,
            "--case-solver",
            solver,
            "--case-regime",
            regime,
            "--case-collocation",
            &grid,
            "--time-limit",
            &limit,
        ],
        &format!("{path} / {solver} / {regime}"),
    )
    .map_err(CtpError::Usage)
}

/// One scaling case in this process (what the child runs).
pub fn run_case(
    vehicles: usize,
    collocation: usize,
    solver: &str,
    time_limit_s: f64,
    within_reach: bool,
) -> Result<CaseRecord, CtpError> {
    let sc = crate::generate::generate(vehicles, SCALING_SEED)?;
    let rss_start_kb = peak_rss_kb();
    let mut opts = regime_options(solver, true, collocation, time_limit_s);
    if within_reach {
        opts.separation_margin = SolveOptions::default().separation_margin;
    }
    let r = solve(&sc, &opts)?;
    let row = SolveRow::from_report(&sc.name, "single", &r);
    Ok(CaseRecord {
        vehicles,
        collocation,
        within_reach,
        solver: solver.to_string(),
        status: r.status,
        iterations: row.iterations,
        solve_s: row.backend_s,
        eval_s: row.eval_s,
        sizes: r.sizes,
        rss_start_kb,
        peak_rss_kb: peak_rss_kb(),
    })
}

fn run_child_case(
    o: &BenchOptions,
    exe: &std::path::Path,
    solver: &str,
    n_v: usize,
    n_c: usize,
    within_reach: bool,
) -> Result<CaseRecord, String> {
    let (nv, nc, limit) = (n_v.to_string(), n_c.to_string(), o.time_limit_s.to_string());
    let mut args = vec![
        "--case-vehicles",
        &nv,
        "--case-collocation",
        &nc,
        "--case-solver",
        solver,
        "--time-limit",
        &limit,
    ];
    if within_reach {
        args.push("--case-within-reach");
    }
    run_child(
        exe,
        &args,
        &format!("N_v {n_v}, N_c {n_c}, {}", separation_label(within_reach)),
    )
}

fn run_peer(o: &BenchOptions, path: &str, n_c: usize) -> Result<PeerRow, String> {
    let out = Command::new(&o.python)
        .arg(&o.peer_script)
        .args([
            path,
            "--json",
            "--collocation",
            &n_c.to_string(),
            "--control-points",
            &CONTROL_POINTS.to_string(),
        ])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", o.python))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = text
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .and_then(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| {
            format!(
                "{path}: no JSON record (exit {:?}): {}",
                out.status.code(),
                String::from_utf8_lossy(&out.stderr).trim()
            )
        })?;
    let num = |k: &str| v.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
    Ok(PeerRow {
        scenario: v
            .get("scenario")
            .and_then(|x| x.as_str())
            .unwrap_or(path)
            .to_string(),
        build_s: num("build_s"),
        solve_s: num("solve_s"),
        eval_s: num("eval_s"),
        iterations: v.get("iterations").and_then(|x| x.as_u64()).unwrap_or(0) as usize,
        objective: num("objective"),
        status: v
            .get("status")
            .and_then(|x| x.as_str())
            .unwrap_or("?")
            .to_string(),
    })
}

/// Whether `python -c "import casadi"` works.
pub fn casadi_available(python: &str) -> bool {
    Command::new(python)
        .args(["-c", "import casadi"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Run every section.
pub fn run(o: &BenchOptions, progress: &mut dyn FnMut(&str)) -> Result<BenchReport, CtpError> {
    for s in &o.solvers {
        o.registry.get(s)?;
    }
    if let Some(s) = &o.scaling_solver {
        o.registry.get(s)?;
    }
    let t0 = Instant::now();
    let mut rep = BenchReport {
        meta: Meta {
            quick: o.quick,
            started_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            load_start: load_average(),
            cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
            time_limit_s: o.time_limit_s,
            solve_grid: o.solve_grid(),
            solve_repeats: o.solve_repeats(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            machine: machine(),
            commit: git_commit(),
            command: std::iter::once("ctp".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" "),
            ..Meta::default()
        },
        ..BenchReport::default()
    };
    progress("(e) expression terms against Rust");
    rep.exprs = crate::bench_expr::rows(if o.quick { 2_000 } else { 20_000 });
    // The children run a private copy of the binary: in a shared tree
    // `target/release/ctp` can be rebuilt (with other features) mid-run.
    let dir = std::env::temp_dir().join(format!("ctp-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CtpError::Usage(format!("{}: {e}", dir.display())))?;
    // Scenario files, then the generated fleets (written next to the copy
    // of the binary; fleets get the single regime only).
    let mut paths: Vec<(String, bool)> = o.scenarios.iter().map(|p| (p.clone(), false)).collect();
    for &n_v in &o.fleets {
        let path = dir.join(format!("fleet-{n_v}.json"));
        std::fs::write(&path, crate::generate::generate_json(n_v, SCALING_SEED)?)
            .map_err(|e| CtpError::Usage(format!("{}: {e}", path.display())))?;
        paths.push((path.to_string_lossy().into_owned(), true));
    }
    let scs = paths
        .iter()
        .map(|(p, _)| Scenario::load(p))
        .collect::<Result<Vec<_>, _>>()?;
    for sc in &scs {
        progress(&format!("(a) {}: build and evaluations", sc.name));
        rep.evals.push(eval_row(sc, o.repetitions())?);
    }
    let copy = dir.join("ctp");
    // /proc/self/exe is the running binary even if its path was replaced
    let src = if std::env::current_exe().ok().as_ref() == Some(&o.exe)
        && std::path::Path::new("/proc/self/exe").exists()
    {
        PathBuf::from("/proc/self/exe")
    } else {
        o.exe.clone()
    };
    let exe = match std::fs::copy(&src, &copy) {
        Ok(_) => copy.clone(),
        Err(_) => o.exe.clone(),
    };
    let regimes: &[(&str, bool)] = if o.quick {
        &[("single", true)]
    } else {
        &[("single", true), ("pipeline", false)]
    };
    for (sc, (path, fleet)) in scs.iter().zip(&paths) {
        for solver in &o.solvers {
            for &(name, single) in regimes {
                if *fleet && !single {
                    continue;
                }
                progress(&format!("(b) {} / {solver} / {name}", sc.name));
                let runs = if single { o.solve_repeats() } else { 1 };
                let mut best: Option<SolveRow> = None;
                for _ in 0..runs {
                    let row = run_child_solve(o, &exe, path, solver, name)?;
                    if let Some(b) = &best {
                        // (a run the time limit cut stops wherever the
                        // clock says: only complete runs must agree)
                        let cut = |r: &SolveRow| r.status == Status::TimeLimit;
                        if !cut(b)
                            && !cut(&row)
                            && (b.objective.to_bits() != row.objective.to_bits()
                                || b.iterations != row.iterations)
                        {
                            return Err(CtpError::Usage(format!(
                                "{} / {solver}: repeated solves differ (J {} vs {}, {} vs {} iterations): not deterministic",
                                sc.name, b.objective, row.objective, b.iterations, row.iterations
                            )));
                        }
                    }
                    if best.as_ref().is_none_or(|b| row.backend_s < b.backend_s) {
                        best = Some(row);
                    }
                }
                rep.solves.extend(best);
            }
        }
    }
    if casadi_available(&o.python) {
        for (sc, (path, _)) in scs.iter().zip(&paths) {
            progress(&format!("(c) {}: CasADi peer", sc.name));
            let mut best: Option<PeerRow> = None;
            for _ in 0..o.solve_repeats() {
                match run_peer(o, path, o.solve_grid()) {
                    Ok(p) => {
                        if best.as_ref().is_none_or(|b| p.solve_s < b.solve_s) {
                            best = Some(p);
                        }
                    }
                    Err(e) => {
                        rep.peer.note += &format!("{e}; ");
                        break;
                    }
                }
            }
            rep.peer.rows.extend(best);
        }
        rep.peer.ratios = peer_ratios(&rep.solves, &rep.peer.rows, &rep.evals);
    } else {
        rep.peer.note = "skipped: casadi not installed".into();
    }
    let scaling_solver = o.scaling_solver.clone().unwrap_or_else(|| {
        // the fastest converged backend of (b), summed over the scenarios
        let mut best: Option<(f64, &str)> = None;
        for s in &o.solvers {
            let rows: Vec<&SolveRow> = rep
                .solves
                .iter()
                .filter(|r| r.regime == "single" && &r.solver == s)
                .collect();
            if rows.is_empty() || !rows.iter().all(|r| r.status.is_success()) {
                continue;
            }
            let t: f64 = rows.iter().map(|r| r.backend_s).sum();
            if best.is_none_or(|(b, _)| t < b) {
                best = Some((t, s));
            }
        }
        best.map_or_else(|| o.solvers[0].clone(), |(_, s)| s.to_string())
    });
    rep.scaling.solver = scaling_solver.clone();
    for within_reach in [false, true] {
        for &n_v in &o.scaling_vehicles() {
            for &n_c in &o.scaling_grids() {
                progress(&format!(
                    "(d) {scaling_solver}: N_v = {n_v}, N_c = {n_c}, {}",
                    separation_label(within_reach)
                ));
                match run_child_case(o, &exe, &scaling_solver, n_v, n_c, within_reach) {
                    Ok(c) => rep.scaling.cases.push(c),
                    Err(e) => rep.scaling.errors.push(e),
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    rep.scaling.set_fits();
    rep.meta.load_end = load_average();
    rep.meta.total_s = t0.elapsed().as_secs_f64();
    Ok(rep)
}

/// Output of a command, trimmed (`None` if it cannot run or fails).
fn command_output(program: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(program).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// `uname -m` and the processor model of /proc/cpuinfo.
pub fn machine() -> String {
    let arch = command_output("uname", &["-m"]).unwrap_or_else(|| std::env::consts::ARCH.into());
    let model = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|c| {
        c.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, m)| m.trim().to_string())
    });
    match model {
        Some(m) => format!("{arch}, {m}"),
        None => arch,
    }
}

/// The git commit of the current directory's tree (`-dirty` when it has
/// uncommitted changes), or `unknown`.
pub fn git_commit() -> String {
    match command_output("git", &["rev-parse", "--short=12", "HEAD"]) {
        Some(c) => {
            match command_output("git", &["status", "--porcelain", "--untracked-files=no"]) {
                Some(st) if !st.is_empty() => format!("{c}-dirty"),
                _ => c,
            }
        }
        None => "unknown".into(),
    }
}

/// `YYYY-MM-DD HH:MM UTC` of a Unix time (the civil calendar from days,
/// H. Hinnant's `civil_from_days`).
pub fn utc_date(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let (hh, mm) = ((unix_s % 86_400) / 3600, (unix_s % 3600) / 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02} {hh:02}:{mm:02} UTC")
}

/// Where `ctp bench --out PATH` writes: `PATH` and `PATH` with the
/// extension `.json` when `PATH` ends in `.md` (`--out docs/results.md`),
/// else `PATH.md` and `PATH.json`.
pub fn report_paths(out: &str) -> (PathBuf, PathBuf) {
    let p = PathBuf::from(out);
    if p.extension().is_some_and(|e| e == "md") {
        (p.clone(), p.with_extension("json"))
    } else {
        (
            PathBuf::from(format!("{out}.md")),
            PathBuf::from(format!("{out}.json")),
        )
    }
}

impl BenchReport {
    /// Write the markdown report and the JSON record ([`report_paths`]),
    /// creating the folder.
    pub fn write(&self, out: &str) -> Result<(PathBuf, PathBuf), CtpError> {
        let (md, json) = report_paths(out);
        let io = |p: &std::path::Path, source| CtpError::Io {
            path: p.display().to_string(),
            source,
        };
        if let Some(dir) = md.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        }
        std::fs::write(&md, self.markdown()).map_err(|e| io(&md, e))?;
        let text = serde_json::to_string_pretty(self).expect("reports serialize");
        std::fs::write(&json, text).map_err(|e| io(&json, e))?;
        Ok((md, json))
    }
}

fn ms(s: f64) -> String {
    format!("{:.3}", s * 1e3)
}

fn exp(e: Option<f64>) -> String {
    e.map_or("-".into(), |v| format!("{v:.2}"))
}

impl BenchReport {
    /// The markdown report.
    pub fn markdown(&self) -> String {
        let m = &self.meta;
        let provenance = format!(
            "Measured {} on {}, at commit `{}`, by `{}` (the command writes this report; run it again to refresh it).",
            utc_date(m.started_unix_s),
            if m.machine.is_empty() { "an unrecorded machine" } else { &m.machine },
            if m.commit.is_empty() { "unknown" } else { &m.commit },
            if m.command.is_empty() { "ctp bench" } else { &m.command },
        );
        let mut s = format!(
            "# ctp bench{}\n\nctp {}, {} CPU(s), load average {:.2} / {:.2} / {:.2} at the start and {:.2} / {:.2} / {:.2} at the end, {:.0} s in all; time limit {} s per solve.\n\n\
             {}\n\n\
             **Only ratios within this one run are meaningful**: the machine is shared and noisy, absolute times move with the load. Single-regime solves (b) and peer solves (c): the fastest of {} run(s) each (the runs agree in everything but time).\n\n",
            if m.quick { " --quick" } else { "" },
            m.version,
            m.cpus,
            m.load_start[0], m.load_start[1], m.load_start[2],
            m.load_end[0], m.load_end[1], m.load_end[2],
            m.total_s,
            m.time_limit_s,
            provenance,
            m.solve_repeats.max(1),
        );
        s += &format!("## (a) Model build and one evaluation (N_c = {NC_FULL}, m = {CONTROL_POINTS}, median)\n\n");
        s += "| scenario | variables | rows | Jacobian nnz | Hessian nnz | reps | build ms | f ms | grad ms | g ms | J ms | H ms |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for e in &self.evals {
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                e.scenario,
                e.sizes[0],
                e.sizes[1],
                e.sizes[2],
                e.sizes[3],
                e.repetitions,
                ms(e.build_s),
                ms(e.eval_s[0]),
                ms(e.eval_s[1]),
                ms(e.eval_s[2]),
                ms(e.eval_s[3]),
                ms(e.eval_s[4])
            );
        }
        for e in &self.evals {
            let total: f64 = e.hessian_profile.iter().map(|p| p.time_s).sum();
            s += &format!(
                "\nHessian profile of {} by term kind (term by term, {} ms in all):\n\n| term kind | terms | ms | share | us/term |\n|---|---:|---:|---:|---:|\n",
                e.scenario,
                ms(total)
            );
            for p in &e.hessian_profile {
                s += &format!(
                    "| {} | {} | {} | {:.1}% | {:.2} |\n",
                    p.kind,
                    p.terms,
                    ms(p.time_s),
                    100.0 * p.time_s / total.max(1e-300),
                    p.time_s * 1e6 / p.terms.max(1) as f64
                );
            }
        }
        s += &format!(
            "\n## (b) Solves (m = {CONTROL_POINTS}; single = one solve on N_c = {} from the straight-line start, no multiresolution, no refinement; pipeline = multiresolution + refinement)\n\n",
            m.solve_grid
        );
        s += "| scenario | solver | regime | N_c | status | fine-grid check | iterations | wall s | backend s | eval s | other s | eval share | objective |\n|---|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|\n";
        for r in &self.solves {
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0}% | {:.10} |\n",
                r.scenario,
                r.solver,
                r.regime,
                r.collocation,
                r.status,
                if r.check_holds { "holds" } else { "fails" },
                r.iterations,
                r.wall_s,
                r.backend_s,
                r.eval_s,
                r.other_s(),
                100.0 * r.eval_s / r.backend_s.max(1e-300),
                r.objective
            );
        }
        s += &format!(
            "\n## (c) CasADi + Ipopt peer (N_c = {}, m = {CONTROL_POINTS}, single solve)\n\n",
            m.solve_grid
        );
        if !self.peer.note.is_empty() {
            s += &format!("{}\n\n", self.peer.note);
        }
        if !self.peer.rows.is_empty() {
            s += "Solve times exclude the model build on both sides (ctp: the backend call; CasADi: the `solver(...)` call); the build ratio is in the second column of the ratio table.\n\n";
            s += "| scenario | build s | solve s | of it evaluations s | iterations | status | objective |\n|---|---:|---:|---:|---:|---|---:|\n";
            for p in &self.peer.rows {
                s += &format!(
                    "| {} | {:.2} | {:.2} | {:.2} | {} | {} | {:.10} |\n",
                    p.scenario, p.build_s, p.solve_s, p.eval_s, p.iterations, p.status, p.objective
                );
            }
            s += "\n| scenario | ctp backend | converged | ctp solve / CasADi solve | (ctp build + solve) / (CasADi build + solve) | ctp evaluations / CasADi evaluations | objective rel. diff | ctp objective no worse |\n|---|---|---|---:|---:|---:|---:|---|\n";
            for r in &self.peer.ratios {
                s += &format!(
                    "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.1e} | {} |\n",
                    r.scenario,
                    r.solver,
                    if r.converged { "yes" } else { "no" },
                    r.solve_ratio,
                    r.total_ratio,
                    r.eval_ratio,
                    r.objective_rel_diff,
                    if r.objective_no_worse { "yes" } else { "no" }
                );
            }
            s += "\nFor the Ipopt backend (the same algorithm as the peer, on rows equal to the peer's wherever |d| >= R/2; the iteration counts above say how far the two Ipopt versions agree) the evaluation ratio compares the derivative code per solve; the rest of its time is Ipopt's own (Debian's Ipopt 3.11 with MUMPS 5.5, the peer's is the Ipopt 3.14 and MUMPS 5.8 bundled with CasADi).\n";
            s += "\n";
            for r in fastest_ratios(&self.peer.ratios) {
                s += &format!(
                    "- **{}: fastest ctp backend / CasADi = {:.2}** ({}{}, solve times; objective {} CasADi's, {:.1e} relative)\n",
                    r.scenario,
                    r.solve_ratio,
                    r.solver,
                    if r.converged { "" } else { ", not converged" },
                    if r.objective_no_worse {
                        "no worse than"
                    } else {
                        "above"
                    },
                    r.objective_rel_diff
                );
            }
        }
        if !self.exprs.is_empty() {
            s += "\n## (e) Expression terms against the same terms in Rust (flat kernel, Jacobian + Hessian, best of 5)\n\n| term | expression | expression ns | Rust ns | expression / Rust |\n|---|---|---:|---:|---:|\n";
            for r in &self.exprs {
                s += &format!(
                    "| {} | `{}` | {:.0} | {:.0} | {:.2} |\n",
                    r.term,
                    r.expr,
                    r.expr_ns,
                    r.rust_ns,
                    r.expr_ns / r.rust_ns
                );
            }
        }
        let sc = &self.scaling;
        s += &format!(
            "\n## (d) Scaling on generated scenarios (`ctp generate --seed {SCALING_SEED}`, {} single solve, m = {CONTROL_POINTS}, each case in a child process)\n\nTwo regimes: every separation row (the peer's NLP of (b) and (c)), and the rows of the pairs within reach (the default separation margin of 3000 m at the straight-line start, with the rows of pairs that come within reach later added by a re-screening stage, as `ctp solve` builds the problem).\n\n",
            sc.solver
        );
        s += "| separation rows | N_v | N_c | status | iterations | total s | ms / iteration | eval share | variables | rows | Jacobian nnz | Hessian nnz | peak RSS MB |\n|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for c in &sc.cases {
            s += &format!(
                "| {} | {} | {} | {} | {} | {:.2} | {:.1} | {:.0}% | {} | {} | {} | {} | {:.1} |\n",
                separation_label(c.within_reach),
                c.vehicles,
                c.collocation,
                c.status,
                c.iterations,
                c.solve_s,
                c.per_iteration_s() * 1e3,
                100.0 * c.eval_s / c.solve_s.max(1e-300),
                c.sizes[0],
                c.sizes[1],
                c.sizes[2],
                c.sizes[3],
                c.peak_rss_kb as f64 / 1024.0
            );
        }
        for e in &sc.errors {
            s += &format!("\nfailed case: {e}\n");
        }
        s += "\nCases stopped by the time limit still give a valid time per iteration. Growth (least squares on logs over every case of the regime with iterations, y ~ N_c^a N_v^b):\n";
        for (wr, fits) in [(false, &sc.fits), (true, &sc.fits_within_reach)] {
            if fits.is_empty() {
                continue;
            }
            s += &format!("\n{}:\n\n", separation_label(wr));
            for f in fits {
                s += &format!(
                    "- {}: grows as N_c^{} N_v^{} (R^2 {:.2}, {} cases)\n",
                    f.quantity,
                    exp(f.exponent_nc),
                    exp(f.exponent_nv),
                    f.r2,
                    f.points
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_bench_covers_fleets_and_32_aircraft() {
        let full = BenchOptions::new(false);
        assert_eq!(full.fleets, vec![4, 8]);
        assert_eq!(full.scaling_vehicles().last(), Some(&32));
        assert_eq!(full.scaling_grids(), vec![25, 50, 100, 200]);
        let quick = BenchOptions::new(true);
        assert!(quick.fleets.is_empty());
        assert_eq!(quick.scaling_vehicles(), vec![2, 4]);
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&mut []).is_nan());
    }

    #[test]
    fn peak_rss_is_read() {
        assert!(peak_rss_kb() > 0);
    }
}
