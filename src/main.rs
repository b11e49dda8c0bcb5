//! The `ctp` command: solve, check, compare and plot cooperative trajectory
//! plans. Exit codes: 0 success, 1 the solve or check did not succeed,
//! 2 bad input or usage, 3 `check` holds for everything it checked but
//! some terms are not checked (Rust terms of another program).

use clap::{Parser, Subcommand};
use ctp::output::{
    figures_table, hash_check, load_solution, objective_table, solution_file, stage_histories,
    summary, try_trajectories, HashCheck,
};
use ctp::pipeline::{all_terms, solve_with, SolveOptions};
use ctp::plot::html::{write_html, write_report_page};
use ctp::plot::{write_plots, PlotInput};
use ctp::CtpError;
use ctp_model::scenario::Scenario;
use ctp_model::Mission;
use std::process::ExitCode;

mod check_cli;
mod replan_cli;
mod simulate_cli;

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
    Solve {
        /// Scenario JSON file.
        scenario: String,
        /// Backend: sqp, ipopt, alm or an adapter compiled in (`ctp
        /// compare --help` lists none; an unknown name lists the known ones).
        #[arg(long, default_value = "sqp")]
        solver: String,
        /// Transcription: flat (B-spline flat outputs) or collocation
        /// (Problem 2 by trapezoidal direct collocation).
        #[arg(long, default_value = "flat")]
        formulation: String,
        /// Collocation intervals N_c (default: the scenario's).
        #[arg(long)]
        collocation: Option<usize>,
        /// Control points per vehicle m (default: the scenario's).
        #[arg(long = "control-points")]
        control_points: Option<usize>,
        /// Solve only the final grid (no coarse-to-fine warm starts).
        #[arg(long = "no-multiresolution")]
        no_multiresolution: bool,
        /// Iteration budget of each coarse grid (its solution only starts
        /// the next grid; a coarse grid at its budget is said in the status
        /// but does not decide it)
        #[arg(long = "coarse-max-iter", default_value_t = 100)]
        coarse_max_iter: usize,
        /// Do not add constraint points where the 20x fine grid is violated.
        #[arg(long = "no-refine")]
        no_refine: bool,
        /// Keep collision rows where aircraft come within d_safe + this many
        /// metres (`inf`: every row).
        #[arg(long = "separation-margin", default_value_t = 3000.0)]
        separation_margin: f64,
        /// Iteration limit per NLP solve.
        #[arg(long = "max-iter", default_value_t = 300)]
        max_iter: usize,
        /// Time limit of the whole run in seconds (every stage gets what is
        /// left; a stage cut short makes the status say so).
        #[arg(long = "time-limit", default_value_t = 600.0)]
        time_limit: f64,
        /// Evaluation budget of the whole run, KIND=N[,KIND=N...] with KIND
        /// objective, gradient, constraints, jacobian or hessian: every
        /// backend stops when a count reaches its limit (status `evaluation
        /// limit`; docs/options.md says how far each may go past it).
        #[arg(long = "max-evals", value_name = "KIND=N,...")]
        max_evals: Option<ctp_solvers::EvalBudget>,
        /// Backend option KEY=VALUE, repeatable: a key of the backend's
        /// option table (docs/options.md; e.g. sqp:
        /// qp, line_search; ipopt: mu_strategy, bound_push). An unknown key
        /// or a bad value is an error listing the known keys (exit 2).
        #[arg(long = "option", value_name = "KEY=VALUE")]
        option: Vec<String>,
        /// Write the solution (interchange format + samples + history).
        #[arg(long)]
        out: Option<String>,
        /// Write SVG figures to this directory.
        #[arg(long)]
        plots: Option<String>,
        /// Write the solution as one self-contained interactive HTML page
        /// (3-D scene, time histories, every term's bounds).
        #[arg(long)]
        html: Option<String>,
        /// No iteration table.
        #[arg(long)]
        quiet: bool,
        /// Backend print level: 0 silent, 1 iteration table (default), 2 and 3
        /// per-iteration diagnostics (QP, Hessian modification, line search)
        #[arg(long = "print-level")]
        print_level: Option<u8>,
        /// Warm start: a solution file of this scenario (its trajectories,
        /// and its multipliers by row name when it has them); the coarse
        /// grids are skipped.
        #[arg(long)]
        init: Option<String>,
    },
    /// Re-plan the rest of a mission in flight: every aircraft from its
    /// planned (or measured) state at --at, after the events, warm-started
    /// from the plan's remainder, verified like any solve.
    Replan {
        /// The scenario the plan was solved for.
        scenario: String,
        /// The plan (a solution file of the scenario).
        plan: String,
        /// Time into the plan, s (aircraft whose plan ends by then have
        /// released: the others are re-planned, held against the releases).
        #[arg(long)]
        at: f64,
        /// An event file (one event object or an array), repeatable:
        /// threat, no_fly_zone, target_moved, aircraft_lost, timing,
        /// measured_state.
        #[arg(long = "event", value_name = "EVENT.json")]
        event: Vec<String>,
        /// Backend.
        #[arg(long, default_value = "sqp")]
        solver: String,
        /// Time limit of the re-plan, s.
        #[arg(long = "time-limit", default_value_t = 60.0)]
        time_limit: f64,
        /// Backend option KEY=VALUE, repeatable.
        #[arg(long = "option", value_name = "KEY=VALUE")]
        option: Vec<String>,
        /// Write the new plan (with its `replan` record).
        #[arg(long)]
        out: Option<String>,
        /// Write the re-plan's derived scenario (what `ctp check` re-derives
        /// from the parent).
        #[arg(long = "scenario-out")]
        scenario_out: Option<String>,
        /// Write SVG figures of the new plan to this directory.
        #[arg(long)]
        plots: Option<String>,
        /// No stage lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Closed loop: plan, fly the plan through the aircraft dynamics under
    /// wind, gusts and control noise, re-plan from the measured states
    /// periodically and at each event; write the flights, every re-plan's
    /// latency and verdict, and the figures.
    Simulate(simulate_cli::SimulateArgs),
    /// Every backend on every scenario from the same start and tolerances.
    Compare {
        /// Scenario JSON files.
        #[arg(required = true)]
        scenarios: Vec<String>,
        /// Comma-separated backends (default: all compiled in).
        #[arg(long, value_delimiter = ',')]
        solvers: Option<Vec<String>>,
        /// Comma-separated formulations: flat, collocation (default: flat).
        #[arg(long, value_delimiter = ',', default_value = "flat")]
        formulations: Vec<String>,
        /// Runs per cell; the median time is reported.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Write REPORT.md and REPORT.json (REPORT without extension).
        #[arg(long)]
        out: Option<String>,
        /// Collocation intervals N_c (default: each scenario's).
        #[arg(long)]
        collocation: Option<usize>,
        /// Solve only the final grid.
        #[arg(long = "no-multiresolution")]
        no_multiresolution: bool,
        /// No fine-grid refinement.
        #[arg(long = "no-refine")]
        no_refine: bool,
        /// Time limit of each run in seconds.
        #[arg(long = "time-limit", default_value_t = 600.0)]
        time_limit: f64,
        /// Evaluation budget of each run, KIND=N[,KIND=N...] with KIND
        /// objective, gradient, constraints, jacobian or hessian: every
        /// backend stops when a count reaches its limit (status `evaluation
        /// limit`; docs/options.md says how far each may go past it).
        #[arg(long = "max-evals", value_name = "KIND=N,...")]
        max_evals: Option<ctp_solvers::EvalBudget>,
        /// Every backend solves exactly the same NLP (the final grid from
        /// the first guess; no coarse grids, no refinement) and is judged by
        /// the NLP's own verdict; the mission check is reported apart.
        #[arg(long = "single-nlp")]
        single_nlp: bool,
        /// Relative objective tolerance: a converged, verified run is
        /// solved when its objective is within this of the best backend's
        /// on the scenario (otherwise a worse optimum).
        #[arg(long = "objective-rtol", default_value_t = ctp::quality::OBJECTIVE_RTOL)]
        objective_rtol: f64,
    },
    /// SVG figures of a solution (top view, 3-D view, altitude, states,
    /// controls, separation, terms, radar exposure, convergence) and/or one
    /// interactive HTML page.
    Plot {
        /// Scenario JSON file.
        scenario: String,
        /// Solution JSON file.
        solution: String,
        /// Output directory of the SVG figures.
        #[arg(long, required_unless_present = "html")]
        out: Option<String>,
        /// Write one self-contained interactive HTML page to this file.
        #[arg(long)]
        html: Option<String>,
    },
    /// Verify a solution file independently on the 20x fine grid.
    Check {
        /// Scenario JSON file.
        scenario: String,
        /// Solution JSON file (interchange format).
        solution: String,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
        /// Collocation grid of the objective's trapezoid and of the 20x
        /// check (default: the file's `collocation_intervals`, else the
        /// scenario's).
        #[arg(long)]
        collocation: Option<usize>,
        /// The parent plan of a re-planned file: the re-plan's scenario is
        /// re-derived from it and the file's `replan` record, and the
        /// junction is checked.
        #[arg(long)]
        parent: Option<String>,
    },
    /// Performance report: evaluations, solves per backend, the CasADi
    /// peer, scaling on generated scenarios (markdown + JSON).
    Bench {
        /// The quick subset (about 2 minutes).
        #[arg(long)]
        quick: bool,
        /// Write the report: REPORT and its .json if REPORT ends in .md
        /// (`--out docs/results.md`), else REPORT.md and REPORT.json.
        #[arg(long)]
        out: Option<String>,
        /// Comma-separated backends (default: all compiled in).
        #[arg(long, value_delimiter = ',')]
        solvers: Option<Vec<String>>,
        /// Backend of the scaling runs (default: the fastest converged one).
        #[arg(long = "scaling-solver")]
        scaling_solver: Option<String>,
        /// Wall-time limit per solve, s (default 60, quick 15).
        #[arg(long = "time-limit")]
        time_limit: Option<f64>,
        /// Internal: run one scaling case with this many vehicles and
        /// print its JSON record.
        #[arg(long = "case-vehicles", hide = true)]
        case_vehicles: Option<usize>,
        /// Internal: N_c of the scaling case.
        #[arg(long = "case-collocation", hide = true, default_value_t = 50)]
        case_collocation: usize,
        /// Internal: backend of the scaling case.
        #[arg(long = "case-solver", hide = true, default_value = "sqp")]
        case_solver: String,
        /// Internal: the scaling case keeps the separation rows of the
        /// pairs within reach only (the default margin).
        #[arg(long = "case-within-reach", hide = true)]
        case_within_reach: bool,
        /// Internal: run one (b) solve of this scenario file (with
        /// --case-solver, --case-collocation, --case-regime) and print its
        /// JSON record.
        #[arg(long = "case-scenario", hide = true)]
        case_scenario: Option<String>,
        /// Internal: regime of the (b) solve: single or pipeline.
        #[arg(long = "case-regime", hide = true, default_value = "single")]
        case_regime: String,
    },
    /// Benchmark suite: generated families and scenario files x backends,
    /// each run in a fresh child process; results in DIR/results.jsonl
    /// (resumable), reports DIR/report.{md,json}, DIR/profile-*.svg.
    Suite {
        /// Suite spec (JSON; see docs/suites.md).
        #[arg(required_unless_present = "run_json")]
        spec: Option<String>,
        /// Output directory (results.jsonl, reports, profiles).
        #[arg(long, required_unless_present = "run_json")]
        out: Option<String>,
        /// Runs at a time, each in its own single-threaded process
        /// (default: the available cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run nothing: rewrite the reports from DIR/results.jsonl (records
        /// of other settings are set aside in DIR/results-other.jsonl, never
        /// deleted; exit 1 when no record matches the spec).
        #[arg(long = "report-only")]
        report_only: bool,
        /// Exit 1 when a run failed (an error, a panic, a crashed or killed
        /// child process), for CI.
        #[arg(long = "fail-on-error")]
        fail_on_error: bool,
        /// Internal: solve one run (JSON) in this process and print its record.
        #[arg(long = "run-json", hide = true)]
        run_json: Option<String>,
    },
    /// Export the NLP ctp solves on the final grid (from the initial guess,
    /// as with --no-multiresolution) as an AMPL .nl file with .row/.col
    /// name files, for SNOPT, Knitro, CONOPT, Ipopt's AMPL driver, CasADi
    /// (docs/export.md).
    Export {
        /// Scenario JSON file.
        scenario: String,
        /// File format (only `nl`).
        #[arg(long, default_value = "nl")]
        format: String,
        /// Output file FILE.nl (FILE.row and FILE.col go beside it).
        #[arg(long)]
        out: String,
        /// Collocation intervals N_c (default: the scenario's).
        #[arg(long)]
        collocation: Option<usize>,
        /// Control points per vehicle m (default: the scenario's).
        #[arg(long = "control-points")]
        control_points: Option<usize>,
        /// Keep collision rows where aircraft come within d_safe + this many
        /// metres at the start (`inf`: every row).
        #[arg(long = "separation-margin", default_value_t = 3000.0)]
        separation_margin: f64,
        /// How branches are written: `if` (AMPL's if-then-else, o35) or
        /// `products` (comparisons times branches, for readers without o35
        /// such as CasADi's NlpBuilder).
        #[arg(long, default_value = "if")]
        branches: String,
    },
    /// Write a generated scenario (N vehicles, obstacles from a seed).
    Generate {
        /// Number of vehicles.
        #[arg(long)]
        vehicles: usize,
        /// PRNG seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// `lanes` (one lane per aircraft) or `crossing` (targets
        /// clustered in reversed order: every path crosses every other).
        #[arg(long, default_value = "lanes")]
        layout: ctp::generate::Layout,
        /// `simultaneous` or `sequence` (shortest path first, at least 10 s
        /// apart).
        #[arg(long, default_value = "simultaneous")]
        arrival: ctp::generate::Arrival,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<String>,
    },
}

/// Largest relative difference between a file's objective and the one
/// recomputed from its trajectories that `ctp check` accepts.
const OBJECTIVE_RTOL: f64 = 1e-6;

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

/// How each path and pairwise row was judged between the samples:
/// certified (convex hull) or sampled, one line per row, for `ctp check`.
fn between_samples(rep: &ctp_model::verify::CheckReport) -> String {
    let certified = rep.certificates.iter().filter(|c| c.certified).count();
    let mut s = format!(
        "between samples                  {certified} of {} path and pairwise rows certified, the rest sampled (fine grid and continuous minima)",
        rep.certificates.len()
    );
    for c in &rep.certificates {
        let how = if c.certified { "certified" } else { "sampled" };
        let name = if c.row.starts_with(&c.term) {
            c.row.clone()
        } else {
            format!("{}.{}", c.term, c.row)
        };
        s += &format!("\n  {name}: {how} ({})", c.detail);
    }
    s
}

fn worst(list: &[ctp_model::verify::Violation], n: usize) -> String {
    list.iter()
        .take(n)
        .map(|v| format!("  {}: {} (scaled {:.3e})\n", v.name, v.detail, v.scaled))
        .collect()
}

/// A progress line every `period` seconds on stderr while a solve runs,
/// also with `--quiet`: the stage and the time since the run started. The
/// thread waits on a channel, so it ends as soon as the solve does.
struct Heartbeat {
    tx: Option<std::sync::mpsc::Sender<String>>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Heartbeat {
    fn start(period: f64) -> Self {
        use std::sync::mpsc::RecvTimeoutError;
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let t0 = std::time::Instant::now();
        let handle = std::thread::spawn(move || {
            let mut stage = String::new();
            let mut next = period;
            loop {
                let wait = (next - t0.elapsed().as_secs_f64()).max(0.0);
                match rx.recv_timeout(std::time::Duration::from_secs_f64(wait)) {
                    Ok(line) => stage = line,
                    Err(RecvTimeoutError::Disconnected) => return,
                    Err(RecvTimeoutError::Timeout) => {
                        let t = t0.elapsed().as_secs_f64();
                        eprintln!("-- still solving after {t:.0} s: {stage}");
                        next += period;
                    }
                }
            }
        });
        Self {
            tx: Some(tx),
            handle: Some(handle),
        }
    }
    fn stage(&self, line: &str) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(line.to_string());
        }
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        // the sender gone, the thread's wait ends at once
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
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
        Cmd::Solve {
            scenario,
            solver,
            formulation,
            collocation,
            control_points,
            no_multiresolution,
            coarse_max_iter,
            no_refine,
            separation_margin,
            max_iter,
            time_limit,
            max_evals,
            option,
            out,
            plots,
            html,
            quiet,
            print_level,
            init,
        } => {
            let sc = load_scenario(&scenario)?;
            let init = init.map(|p| replan_cli::load_init(&sc, &p)).transpose()?;
            let backend_options = parse_options(&option)?;
            let mut opts = SolveOptions {
                formulation: formulation.parse()?,
                solver,
                collocation,
                control_points,
                coarse_max_iterations: coarse_max_iter,
                refine: !no_refine,
                separation_margin,
                time_limit_s: time_limit,
                multiresolution: !no_multiresolution && init.is_none(),
                init,
                registry: ctp::registry(),
                ..SolveOptions::default()
            };
            opts.settings = opts
                .settings
                .with_max_iterations(max_iter)
                .with_budget(max_evals.unwrap_or_default())
                .with_print_level(print_level.unwrap_or(if quiet { 0 } else { 1 }));
            for (k, v) in backend_options {
                opts.settings = opts.settings.with_option(k, v);
            }
            let beat = Heartbeat::start(30.0);
            let report = solve_with(&sc, &opts, &mut |line| {
                beat.stage(line);
                if !quiet {
                    eprintln!("== {line}");
                }
            })?;
            drop(beat);
            println!(
                "{} with {}: {} stage(s)\n",
                sc.name,
                report.solver,
                report.stages.len()
            );
            println!("{}", figures_table(&report.check));
            println!("{}", objective_table(&report.check));
            print!("{}", summary(&report));
            if let Some(path) = out {
                create_parent(&path)?;
                solution_file(&report).save(&path).map_err(CtpError::from)?;
                println!("solution written to {path}");
            }
            write_figures(&sc, &report, &opts, plots.as_deref(), html.as_deref())?;
            if report.success() {
                Ok(())
            } else {
                Err(Fail::NotSolved(format!(
                    "not solved: {}; {}",
                    report.verdict(),
                    report.failure_cause(5)
                )))
            }
        }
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
        Cmd::Replan {
            scenario,
            plan,
            at,
            event,
            solver,
            time_limit,
            option,
            out,
            scenario_out,
            plots,
            quiet,
        } => {
            let t0 = std::time::Instant::now();
            let sc = load_scenario(&scenario)?;
            let (sha, parent, multipliers) = replan_cli::load_parent(&sc, &plan)?;
            let events = replan_cli::load_events(&event)?;
            let derived =
                ctp::replan::derive(&sc, &parent, multipliers.as_ref(), &sha, at, &events)?;
            for n in &derived.notes {
                println!("measured state beyond the mission's limits, the start put on them: {n}");
            }
            let mut opts = SolveOptions {
                solver,
                time_limit_s: time_limit,
                registry: ctp::registry(),
                ..SolveOptions::default()
            };
            for (k, v) in parse_options(&option)? {
                opts.settings = opts.settings.with_option(k, v);
            }
            if let Some(p) = &scenario_out {
                create_parent(p)?;
                let text = derived.scenario.to_json_string().map_err(CtpError::from)?;
                std::fs::write(p, text).map_err(|source| CtpError::Io {
                    path: p.clone(),
                    source,
                })?;
            }
            let rr = ctp::replan::replan(derived, &opts, &mut |line| {
                if !quiet {
                    eprintln!("== {line}");
                }
            })?;
            let report = &rr.report;
            let parent_holds = rr.parent_remainder.holds();
            println!(
                "{} re-planned at t = {at} s after {} event(s) with {}: {} stage(s), {} iterations, {:.3} s of solves, {:.3} s in all",
                sc.name,
                events.len(),
                report.solver,
                report.stages.len(),
                report.iterations(),
                report.solve_time_s,
                t0.elapsed().as_secs_f64()
            );
            if parent_holds {
                println!(
                    "the parent's remainder meets the new mission (the re-plan improves on it)"
                );
            } else {
                println!(
                    "the parent's remainder no longer meets the new mission ({} violated condition(s)), worst:\n{}",
                    rr.parent_remainder.violations.len(),
                    worst(&rr.parent_remainder.violations, 3)
                );
            }
            println!("{}", figures_table(&report.check));
            print!("{}", summary(report));
            println!(
                "junction with the parent (rel.)  position {:.1e}, velocity {:.1e}, acceleration {:.1e}",
                rr.junction.position, rr.junction.velocity, rr.junction.acceleration
            );
            if let Some(path) = out {
                create_parent(&path)?;
                rr.solution_file().save(&path).map_err(CtpError::from)?;
                println!("re-plan written to {path}");
            }
            opts.terms.extend(rr.replan.terms.clone());
            write_figures(&rr.replan.scenario, report, &opts, plots.as_deref(), None)?;
            if report.success() {
                Ok(())
            } else {
                Err(Fail::NotSolved(format!(
                    "re-plan not solved: {}; the parent plan is unchanged on disk and its remainder {}; worst violations on the fine grid:\n{}",
                    report.verdict(),
                    if parent_holds { "still meets the new mission" } else { "does NOT meet the new mission" },
                    worst(&report.check.violations, 5)
                )))
            }
        }
        Cmd::Compare {
            scenarios,
            solvers,
            formulations,
            repeat,
            out,
            collocation,
            no_multiresolution,
            no_refine,
            time_limit,
            max_evals,
            single_nlp,
            objective_rtol,
        } => {
            let scs = scenarios
                .iter()
                .map(|p| load_scenario(p))
                .collect::<Result<Vec<_>, _>>()?;
            let registry = ctp::registry();
            let solvers =
                solvers.unwrap_or_else(|| registry.names().into_iter().map(String::from).collect());
            let mut base = SolveOptions {
                collocation,
                multiresolution: !no_multiresolution,
                refine: !no_refine,
                time_limit_s: time_limit,
                registry,
                ..SolveOptions::default()
            };
            base.settings.budget = max_evals.unwrap_or_default();
            let cs = ctp::compare::CompareSettings {
                repeat,
                mode: if single_nlp {
                    ctp::quality::Mode::SingleNlp
                } else {
                    ctp::quality::Mode::Pipeline
                },
                objective_rtol,
            };
            let formulations = formulations
                .iter()
                .map(|f| f.parse())
                .collect::<Result<Vec<ctp::pipeline::Formulation>, _>>()?;
            let rep = ctp::compare::compare_formulations(
                &scs,
                &formulations,
                &solvers,
                &cs,
                &base,
                &mut |l| eprintln!("== {l}"),
            )?;
            let md = rep.markdown(true);
            print!("{md}");
            if let Some(path) = out {
                write_report(&path, &md, &rep)?;
                let page = format!("{path}.html");
                write_report_page(std::path::Path::new(&page), "ctp compare", &md, &[])?;
                println!("page written to {page}");
            }
            if rep.all_solved() {
                Ok(())
            } else {
                Err(Fail::NotSolved(
                    "compare: not every backend solved every scenario (verdict column)".into(),
                ))
            }
        }
        Cmd::Plot {
            scenario,
            solution,
            out,
            html,
        } => {
            let sc = load_scenario(&scenario)?;
            let sol = load_solution(&sc, &solution)?;
            let mission = Mission::from_scenario(&sc);
            let traj = try_trajectories(&mission, &sol).map_err(CtpError::from)?;
            if let HashCheck::Differs { file, scenario } = hash_check(&sc, &sol) {
                eprintln!(
                    "ctp: note: the solution was written for another scenario content (file {file}, scenario {scenario})"
                );
            }
            // the iteration history of every stage, when the file has them
            let solver = sol
                .extra
                .get("solver")
                .and_then(|v| v.as_str())
                .unwrap_or("solver")
                .to_string();
            let histories = match stage_histories(&sol) {
                Ok(stages) => vec![(solver, stages.into_iter().flatten().collect())],
                Err(why) => {
                    eprintln!("ctp: note: convergence.svg not drawn: {why}");
                    Vec::new()
                }
            };
            if traj.len() < 2 {
                eprintln!("ctp: note: separation.svg not drawn: the mission has one vehicle");
            }
            if mission.radars.is_empty() {
                eprintln!("ctp: note: exposure.svg not drawn: the mission has no radars");
            }
            let terms = all_terms(&sc, &mission, &SolveOptions::default())?;
            let input = PlotInput {
                mission: &mission,
                trajectories: &traj,
                histories: &histories,
                terms: Some(&terms),
            };
            if let Some(out) = out {
                for f in write_plots(&input, std::path::Path::new(&out))? {
                    println!("{}", f.display());
                }
            }
            if let Some(path) = html {
                write_html(&input, std::path::Path::new(&path))?;
                println!("{path}");
            }
            Ok(())
        }
        Cmd::Check {
            scenario,
            solution,
            json,
            collocation,
            parent,
        } => check_cli::run(check_cli::Args {
            scenario: &scenario,
            solution: &solution,
            json,
            collocation,
            parent: parent.as_deref(),
        }),
        Cmd::Bench {
            quick,
            out,
            solvers,
            scaling_solver,
            time_limit,
            case_vehicles,
            case_collocation,
            case_solver,
            case_within_reach,
            case_scenario,
            case_regime,
        } => {
            let mut o = ctp::bench::BenchOptions::new(quick);
            if let Some(t) = time_limit {
                o.time_limit_s = t;
            }
            if let Some(path) = case_scenario {
                let row = ctp::bench::run_solve_case(
                    &path,
                    &case_solver,
                    &case_regime,
                    case_collocation,
                    o.time_limit_s,
                )?;
                println!("{}", serde_json::to_string(&row).expect("serializes"));
                return Ok(());
            }
            if let Some(n_v) = case_vehicles {
                let rec = ctp::bench::run_case(
                    n_v,
                    case_collocation,
                    &case_solver,
                    o.time_limit_s,
                    case_within_reach,
                )?;
                println!("{}", serde_json::to_string(&rec).expect("serializes"));
                return Ok(());
            }
            if let Some(s) = solvers {
                o.solvers = s;
            }
            o.scaling_solver = scaling_solver;
            let rep = ctp::bench::run(&o, &mut |l| eprintln!("== {l}"))?;
            print!("{}", rep.markdown());
            if let Some(path) = out {
                let (md, json) = rep.write(&path)?;
                println!("report written to {} and {}", md.display(), json.display());
            }
            Ok(())
        }
        Cmd::Suite {
            spec,
            out,
            jobs,
            report_only,
            fail_on_error,
            run_json,
        } => {
            let registry = ctp::registry();
            if let Some(json) = run_json {
                let run: ctp::suite::Run = serde_json::from_str(&json)
                    .map_err(|e| CtpError::Usage(format!("--run-json: {e}")))?;
                println!("{}", ctp::suite::run_one(&run, &registry).to_line());
                return Ok(());
            }
            let (spec_path, out) = (spec.expect("clap"), out.expect("clap"));
            let spec = ctp::suite::Spec::load(&spec_path, &registry)?;
            let dir = std::path::PathBuf::from(&out);
            if !report_only {
                run_suite(&spec, &dir, jobs)?;
            }
            finish_suite(&spec, &dir, fail_on_error)
        }
        Cmd::Export {
            scenario,
            format,
            out,
            collocation,
            control_points,
            separation_margin,
            branches,
        } => {
            use ctp_autodiff::nl::{Branches, NlOptions};
            if format != "nl" {
                return Err(Fail::Input(CtpError::Usage(format!(
                    "--format: unknown format `{format}` (nl)"
                ))));
            }
            let branches = match branches.as_str() {
                "if" => Branches::IfThenElse,
                "products" => Branches::Products,
                b => {
                    return Err(Fail::Input(CtpError::Usage(format!(
                        "--branches: unknown value `{b}` (if or products)"
                    ))))
                }
            };
            let sc = load_scenario(&scenario)?;
            let opts = SolveOptions {
                collocation,
                control_points,
                multiresolution: false,
                refine: false,
                separation_margin,
                registry: ctp::registry(),
                ..SolveOptions::default()
            };
            let nl = NlOptions {
                branches,
                name: sc.name.clone(),
            };
            let ex =
                ctp_pipeline::export::export_nl(&sc, &opts, &nl, &mut |l| eprintln!("== {l}"))?;
            create_parent(&out)?;
            let paths = ctp_pipeline::export::write_files(&ex.files, std::path::Path::new(&out))?;
            let st = &ex.files.stats;
            println!(
                "{}: {} variables, {} rows ({} nonlinear), {} Jacobian and {} gradient nonzeros, {} defined variables, {} branches",
                sc.name,
                st.vars,
                st.rows,
                st.nonlinear_rows,
                st.jacobian_nonzeros,
                st.gradient_nonzeros,
                st.defined,
                st.branches
            );
            println!(
                "objective at the start {:.12e}; recorded rows agree with ctp's to {:.1e} (relative) there",
                ctp_autodiff::Nlp::objective(&ex.problem, ctp_autodiff::Nlp::initial_point(&ex.problem)),
                ex.recorded.value_gap
            );
            for p in &paths {
                println!("written {}", p.display());
            }
            Ok(())
        }
        Cmd::Generate {
            vehicles,
            seed,
            layout,
            arrival,
            out,
        } => {
            let json = ctp::generate::generate_json_with(&ctp::generate::Generate {
                vehicles,
                seed,
                layout,
                arrival,
            })?;
            match out {
                Some(path) => {
                    std::fs::write(&path, json).map_err(|source| CtpError::Io {
                        path: path.clone(),
                        source,
                    })?;
                    println!("scenario written to {path}");
                }
                None => print!("{json}"),
            }
            Ok(())
        }
    }
}

/// `ctp suite` without `--report-only`: every pending run in a child
/// process of this binary.
fn run_suite(
    spec: &ctp::suite::Spec,
    dir: &std::path::Path,
    jobs: Option<usize>,
) -> Result<(), Fail> {
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(Fail::Input(CtpError::Usage(
            "--jobs must be at least 1".into(),
        )));
    }
    let exe = ctp::suite_child::child_exe();
    let results = dir.join(ctp::suite::RESULTS_FILE);
    let done = ctp::suite::load_dir(dir)?;
    let todo = ctp::suite::pending(spec, &done).len();
    eprintln!(
        "== suite {}: {} runs, {} already in {}, {todo} to run on {jobs} job(s)",
        spec.name,
        spec.runs.len(),
        spec.runs.len() - todo,
        dir.display()
    );
    ctp::suite::run_parallel(
        spec,
        &results,
        jobs,
        &|run| ctp::suite_child::run_in_child(&exe, run),
        &mut |k, n, r| {
            eprintln!(
                "== [{k}/{n}] {} / {}: {}{}, {} iterations, {:.2} s",
                r.case,
                r.backend,
                r.status,
                match r.check_holds {
                    Some(false) => ", check fails",
                    _ => "",
                },
                r.iterations,
                r.solve_time_s
            )
        },
    )?;
    Ok(())
}

/// The reports of a suite; exit 1 when no record matches the spec, or with
/// `--fail-on-error` when a run failed.
fn finish_suite(
    spec: &ctp::suite::Spec,
    dir: &std::path::Path,
    fail_on_error: bool,
) -> Result<(), Fail> {
    let fin = ctp::suite::finish(spec, dir)?;
    if fin.set_aside > 0 || fin.restored > 0 || fin.unparsable > 0 {
        eprintln!(
            "== {} record(s) of other runs or settings set aside in {}, {} taken back from it, {} unparsable line(s) moved to {} ({} record(s) set aside in all)",
            fin.set_aside,
            ctp::suite::OTHER_FILE,
            fin.restored,
            fin.unparsable,
            ctp::suite::UNPARSABLE_FILE,
            fin.other
        );
    }
    print!("{}", fin.report.backend_table());
    for f in &fin.files {
        println!("{}", f.display());
    }
    // one page of the report: its markdown and profiles
    let page = dir.join("report.html");
    let svgs: Vec<_> = fin
        .files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "svg"))
        .cloned()
        .collect();
    write_report_page(
        &page,
        &format!("ctp suite {}", spec.name),
        &fin.report.markdown(),
        &svgs,
    )?;
    println!("{}", page.display());
    if fin.report.recorded == 0 {
        return Err(Fail::NotSolved(format!(
            "suite {}: no record in {} matches the spec's runs ({} record(s) of other runs or settings kept in {})",
            spec.name,
            dir.join(ctp::suite::RESULTS_FILE).display(),
            fin.other,
            ctp::suite::OTHER_FILE
        )));
    }
    let failed: Vec<String> = fin
        .report
        .case_rows
        .iter()
        .flat_map(|r| r.results.iter().flatten())
        .filter(|r| r.run_failed())
        .map(|r| format!("{} / {}: {}", r.case, r.backend, r.status))
        .collect();
    if fail_on_error && !failed.is_empty() {
        return Err(Fail::NotSolved(format!(
            "suite {}: {} run(s) failed: {}",
            spec.name,
            failed.len(),
            failed.join(", ")
        )));
    }
    Ok(())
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
