//! `ctp solve`: the pipeline of [`ctp::pipeline`] on one scenario, its
//! tables, solution file and figures, with a heartbeat on stderr.

use super::{create_parent, load_scenario, parse_options, write_figures, Fail};
use ctp::output::{figures_table, objective_table, solution_file, summary};
use ctp::pipeline::{solve_with, SolveOptions};
use ctp::CtpError;

/// The options of `ctp solve`.
#[derive(clap::Args)]
pub struct SolveArgs {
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
}

/// `ctp solve`.
pub fn run(a: SolveArgs) -> Result<(), Fail> {
    let SolveArgs {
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
    } = a;
    let sc = load_scenario(&scenario)?;
    let init = init
        .map(|p| super::replan_cli::load_init(&sc, &p))
        .transpose()?;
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
