//! The `ctp` command: solve, check, compare and plot cooperative trajectory
//! plans. Exit codes: 0 success, 1 the solve or check did not succeed,
//! 2 bad input or usage, 3 `check` holds for everything it checked but
//! some terms are not checked (Rust terms of another program).

use clap::{Parser, Subcommand};
use ctp::pipeline::{all_terms, SolveOptions};
use ctp::plot::html::write_html;
use ctp::plot::{write_plots, PlotInput};
use ctp::CtpError;
use ctp_model::scenario::Scenario;
use std::process::ExitCode;

mod bench_cli;
mod check_cli;
mod compare_cli;
mod export_cli;
mod generate_cli;
mod plot_cli;
mod replan_cli;
mod simulate_cli;
mod solve_cli;
mod suite_cli;

#[derive(Parser)]
#[command(
    name = "ctp",
    version,
    about = "Cooperative trajectory planning for several UCAVs (differential flatness + B-splines + NLP)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Solve a scenario and print the figures table.
    Solve(solve_cli::SolveArgs),
    /// Re-plan the rest of a mission in flight: every aircraft from its
    /// planned (or measured) state at --at, after the events, warm-started
    /// from the plan's remainder, verified like any solve.
    Replan(replan_cli::ReplanArgs),
    /// Closed loop: plan, fly the plan through the aircraft dynamics under
    /// wind, gusts and control noise, re-plan from the measured states
    /// periodically and at each event; write the flights, every re-plan's
    /// latency and verdict, and the figures.
    Simulate(simulate_cli::SimulateArgs),
    /// Every backend on every scenario from the same start and tolerances.
    Compare(compare_cli::CompareArgs),
    /// SVG figures of a solution (top view, 3-D view, altitude, states,
    /// controls, separation, terms, radar exposure, convergence) and/or one
    /// interactive HTML page.
    Plot(plot_cli::PlotArgs),
    /// Verify a solution file independently on the 20x fine grid.
    Check(check_cli::CheckArgs),
    /// Performance report: evaluations, solves per backend, the CasADi
    /// peer, scaling on generated scenarios (markdown + JSON).
    Bench(bench_cli::BenchArgs),
    /// Benchmark suite: generated families and scenario files x backends,
    /// each run in a fresh child process; results in DIR/results.jsonl
    /// (resumable), reports DIR/report.{md,json}, DIR/profile-*.svg.
    Suite(suite_cli::SuiteArgs),
    /// Export the NLP ctp solves on the final grid (from the initial guess,
    /// as with --no-multiresolution) as an AMPL .nl file with .row/.col
    /// name files, for SNOPT, Knitro, CONOPT, Ipopt's AMPL driver, CasADi
    /// (docs/export.md).
    Export(export_cli::ExportArgs),
    /// Write a generated scenario (N vehicles, obstacles from a seed).
    Generate(generate_cli::GenerateArgs),
}

enum Fail {
    /// Exit 1 with a message.
    NotSolved(String),
    /// Exit 3: everything checked holds, something was not checked (named).
    Unchecked(String),
    /// Exit 2.
    Input(CtpError),
}

impl From<CtpError> for Fail {
    fn from(e: CtpError) -> Self {
        Fail::Input(e)
    }
}

fn load_scenario(path: &str) -> Result<Scenario, CtpError> {
    let sc = Scenario::load(path)?;
    let names: Vec<&str> = sc.vehicles.iter().map(|v| v.name.as_str()).collect();
    for w in ctp_model::expr::singular_warnings(&sc.terms, &names, sc.gravity) {
        eprintln!("ctp: warning: {path}: {w}");
    }
    Ok(sc)
}

/// Create the directory an output file goes into.
fn create_parent(path: &str) -> Result<(), CtpError> {
    match std::path::Path::new(path).parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).map_err(|source| CtpError::Io {
                path: dir.display().to_string(),
                source,
            })
        }
        _ => Ok(()),
    }
}

/// Write `PATH.md` and `PATH.json` of a report.
fn write_report(path: &str, md: &str, rep: &impl serde::Serialize) -> Result<(), CtpError> {
    create_parent(path)?;
    let write = |p: String, s: &str| {
        std::fs::write(&p, s).map_err(|source| CtpError::Io {
            path: p.clone(),
            source,
        })
    };
    write(format!("{path}.md"), md)?;
    write(
        format!("{path}.json"),
        &serde_json::to_string_pretty(rep).expect("reports serialize"),
    )?;
    println!("report written to {path}.md and {path}.json");
    Ok(())
}

/// The figures of a solve (`--plots DIR`) and its interactive page
/// (`--html PAGE`), with the stages' iteration history and every term of
/// the solve drawn.
fn write_figures(
    sc: &Scenario,
    report: &ctp::pipeline::SolveReport,
    opts: &SolveOptions,
    plots: Option<&str>,
    html: Option<&str>,
) -> Result<(), CtpError> {
    if plots.is_none() && html.is_none() {
        return Ok(());
    }
    let history: Vec<_> = report
        .stages
        .iter()
        .flat_map(|s| s.history.iter().cloned())
        .collect();
    let terms = all_terms(sc, &report.mission, opts)?;
    let histories = [(report.solver.clone(), history)];
    let input = PlotInput {
        mission: &report.mission,
        trajectories: &report.trajectories,
        histories: &histories,
        terms: Some(&terms),
    };
    if let Some(dir) = plots {
        let files = write_plots(&input, std::path::Path::new(dir))?;
        println!("{} figures written to {dir}", files.len());
    }
    if let Some(path) = html {
        write_html(&input, std::path::Path::new(path))?;
        println!("page written to {path}");
    }
    Ok(())
}

fn worst(list: &[ctp_model::verify::Violation], n: usize) -> String {
    list.iter()
        .take(n)
        .map(|v| format!("  {}: {} (scaled {:.3e})\n", v.name, v.detail, v.scaled))
        .collect()
}

/// `KEY=VALUE` pairs of `--option`.
fn parse_options(raw: &[String]) -> Result<Vec<(String, String)>, Fail> {
    raw.iter()
        .map(|o| match o.split_once('=') {
            Some((k, v)) if !k.trim().is_empty() => {
                Ok((k.trim().to_string(), v.trim().to_string()))
            }
            _ => Err(Fail::Input(CtpError::Usage(format!(
                "--option expects KEY=VALUE, got `{o}`"
            )))),
        })
        .collect()
}

fn run(cli: Cli) -> Result<(), Fail> {
    match cli.cmd {
        Cmd::Solve(a) => solve_cli::run(a),
        Cmd::Simulate(args) => {
            let (ok, text) = simulate_cli::run(args)?;
            println!("{text}");
            if ok {
                Ok(())
            } else {
                Err(Fail::NotSolved(
                    "the simulation did not meet the mission: a solve failed or the flown trajectories violate a row (see above)".into(),
                ))
            }
        }
        Cmd::Replan(a) => replan_cli::run(a),
        Cmd::Compare(a) => compare_cli::run(a),
        Cmd::Plot(a) => plot_cli::run(a),
        Cmd::Check(a) => check_cli::run_args(a),
        Cmd::Bench(a) => bench_cli::run(a),
        Cmd::Suite(a) => suite_cli::run(a),
        Cmd::Export(a) => export_cli::run(a),
        Cmd::Generate(a) => generate_cli::run(a),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Fail::NotSolved(msg)) => {
            eprintln!("ctp: {msg}");
            ExitCode::from(1)
        }
        Err(Fail::Input(e)) => {
            eprintln!("ctp: error: {e}");
            ExitCode::from(2)
        }
        Err(Fail::Unchecked(msg)) => {
            eprintln!("ctp: {msg}");
            ExitCode::from(3)
        }
    }
}
