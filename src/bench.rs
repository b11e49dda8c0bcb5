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

mod child;
mod fit;
mod markdown;
mod measure;
mod report;

use crate::CtpError;
pub use child::{casadi_available, regime_options, run_case, run_solve_case};
use child::{run_child_case, run_child_solve, run_peer};
use ctp_model::scenario::Scenario;
use ctp_solvers::Status;
pub use fit::{fastest_ratios, fit_power_law, peer_ratios, scaling_fits, PowerFit};
pub use markdown::report_paths;
pub use measure::{eval_row, git_commit, load_average, machine, peak_rss_kb, utc_date};
pub use report::{
    separation_label, BenchReport, CaseRecord, EvalRow, Meta, PeerRow, PeerSection, ProfileRow,
    RatioRow, ScalingSection, SolveRow,
};
use std::path::PathBuf;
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
        meta: start_meta(o),
        ..BenchReport::default()
    };
    progress("(e) expression terms against Rust");
    rep.exprs = crate::bench_expr::rows(if o.quick { 2_000 } else { 20_000 });
    // The children run a private copy of the binary: in a shared tree
    // `target/release/ctp` can be rebuilt (with other features) mid-run.
    let dir = std::env::temp_dir().join(format!("ctp-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CtpError::Usage(format!("{}: {e}", dir.display())))?;
    let paths = scenario_paths(o, &dir)?;
    let scs = paths
        .iter()
        .map(|(p, _)| Scenario::load(p))
        .collect::<Result<Vec<_>, _>>()?;
    for sc in &scs {
        progress(&format!("(a) {}: build and evaluations", sc.name));
        rep.evals.push(eval_row(sc, o.repetitions())?);
    }
    let exe = private_copy(o, &dir);
    rep.solves = solve_section(o, &exe, &scs, &paths, progress)?;
    if casadi_available(&o.python) {
        peer_section(o, &scs, &paths, &mut rep, progress);
    } else {
        rep.peer.note = "skipped: casadi not installed".into();
    }
    let scaling_solver = o
        .scaling_solver
        .clone()
        .unwrap_or_else(|| fastest_converged(o, &rep.solves));
    rep.scaling.solver = scaling_solver.clone();
    scaling_section(o, &exe, &scaling_solver, &mut rep.scaling, progress);
    let _ = std::fs::remove_dir_all(&dir);
    rep.scaling.set_fits();
    rep.meta.load_end = load_average();
    rep.meta.total_s = t0.elapsed().as_secs_f64();
    Ok(rep)
}

/// The conditions at the start of a run.
fn start_meta(o: &BenchOptions) -> Meta {
    Meta {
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
    }
}

/// Scenario files, then the generated fleets (written into `dir`, next to
/// the copy of the binary), each with whether it is a fleet (fleets get
/// the single regime only).
fn scenario_paths(
    o: &BenchOptions,
    dir: &std::path::Path,
) -> Result<Vec<(String, bool)>, CtpError> {
    let mut paths: Vec<(String, bool)> = o.scenarios.iter().map(|p| (p.clone(), false)).collect();
    for &n_v in &o.fleets {
        let path = dir.join(format!("fleet-{n_v}.json"));
        std::fs::write(&path, crate::generate::generate_json(n_v, SCALING_SEED)?)
            .map_err(|e| CtpError::Usage(format!("{}: {e}", path.display())))?;
        paths.push((path.to_string_lossy().into_owned(), true));
    }
    Ok(paths)
}

/// The binary the children run: a copy in `dir` (the configured one where
/// the copy fails).
fn private_copy(o: &BenchOptions, dir: &std::path::Path) -> PathBuf {
    let copy = dir.join("ctp");
    // /proc/self/exe is the running binary even if its path was replaced
    let src = if std::env::current_exe().ok().as_ref() == Some(&o.exe)
        && std::path::Path::new("/proc/self/exe").exists()
    {
        PathBuf::from("/proc/self/exe")
    } else {
        o.exe.clone()
    };
    match std::fs::copy(&src, &copy) {
        Ok(_) => copy.clone(),
        Err(_) => o.exe.clone(),
    }
}

/// Section (b): every scenario x backend x regime, the fastest of the
/// repeated single-regime runs (which must agree in all but time).
fn solve_section(
    o: &BenchOptions,
    exe: &std::path::Path,
    scs: &[Scenario],
    paths: &[(String, bool)],
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<SolveRow>, CtpError> {
    let regimes: &[(&str, bool)] = if o.quick {
        &[("single", true)]
    } else {
        &[("single", true), ("pipeline", false)]
    };
    let mut solves = Vec::new();
    for (sc, (path, fleet)) in scs.iter().zip(paths) {
        for solver in &o.solvers {
            for &(name, single) in regimes {
                if *fleet && !single {
                    continue;
                }
                progress(&format!("(b) {} / {solver} / {name}", sc.name));
                let runs = if single { o.solve_repeats() } else { 1 };
                let mut best: Option<SolveRow> = None;
                for _ in 0..runs {
                    let row = run_child_solve(o, exe, path, solver, name)?;
                    if let Some(b) = &best {
                        same_but_time(&sc.name, solver, b, &row)?;
                    }
                    if best.as_ref().is_none_or(|b| row.backend_s < b.backend_s) {
                        best = Some(row);
                    }
                }
                solves.extend(best);
            }
        }
    }
    Ok(solves)
}

/// Two runs of one solve agree in objective and iterations (a run the time
/// limit cut stops wherever the clock says: only complete runs must agree).
fn same_but_time(
    scenario: &str,
    solver: &str,
    b: &SolveRow,
    row: &SolveRow,
) -> Result<(), CtpError> {
    let cut = |r: &SolveRow| r.status == Status::TimeLimit;
    if !cut(b)
        && !cut(row)
        && (b.objective.to_bits() != row.objective.to_bits() || b.iterations != row.iterations)
    {
        return Err(CtpError::Usage(format!(
            "{scenario} / {solver}: repeated solves differ (J {} vs {}, {} vs {} iterations): not deterministic",
            b.objective, row.objective, b.iterations, row.iterations
        )));
    }
    Ok(())
}

/// Section (c): the CasADi peer on every scenario, the fastest of its
/// repeats, and the ratios against (b).
fn peer_section(
    o: &BenchOptions,
    scs: &[Scenario],
    paths: &[(String, bool)],
    rep: &mut BenchReport,
    progress: &mut dyn FnMut(&str),
) {
    for (sc, (path, _)) in scs.iter().zip(paths) {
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
}

/// The backend of the scaling runs when none is named: the fastest
/// converged backend of (b), summed over the scenarios (else the first).
fn fastest_converged(o: &BenchOptions, solves: &[SolveRow]) -> String {
    let mut best: Option<(f64, &str)> = None;
    for s in &o.solvers {
        let rows: Vec<&SolveRow> = solves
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
}

/// Section (d): both separation regimes x fleet sizes x grids, each case
/// in a child process; a failed case is recorded, not fatal.
fn scaling_section(
    o: &BenchOptions,
    exe: &std::path::Path,
    solver: &str,
    scaling: &mut ScalingSection,
    progress: &mut dyn FnMut(&str),
) {
    for within_reach in [false, true] {
        for &n_v in &o.scaling_vehicles() {
            for &n_c in &o.scaling_grids() {
                progress(&format!(
                    "(d) {solver}: N_v = {n_v}, N_c = {n_c}, {}",
                    separation_label(within_reach)
                ));
                match run_child_case(o, exe, solver, n_v, n_c, within_reach) {
                    Ok(c) => scaling.cases.push(c),
                    Err(e) => scaling.errors.push(e),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::measure::median;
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
