//! `ctp bench`: the performance report of [`ctp::bench`], and its internal
//! one-case modes run in child processes.

use super::Fail;

/// The options of `ctp bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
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
}

/// `ctp bench`.
pub fn run(a: BenchArgs) -> Result<(), Fail> {
    let BenchArgs {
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
    } = a;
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
