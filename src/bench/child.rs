//! The solves of `ctp bench` in child processes of this binary (sections
//! (b) and (d)) and the CasADi peer in Python (section (c)).

use super::report::{CaseRecord, PeerRow, SolveRow};
use super::{peak_rss_kb, separation_label, BenchOptions, CONTROL_POINTS, SCALING_SEED};
use crate::pipeline::{solve, SolveOptions};
use crate::CtpError;
use ctp_model::scenario::Scenario;
use std::process::Command;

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
pub(super) fn run_child_solve(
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

pub(super) fn run_child_case(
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

pub(super) fn run_peer(o: &BenchOptions, path: &str, n_c: usize) -> Result<PeerRow, String> {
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
