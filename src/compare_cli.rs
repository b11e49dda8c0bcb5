//! `ctp compare`: every backend on every scenario from the same start and
//! tolerances ([`ctp::compare`]), as a markdown and JSON report.

use super::{load_scenario, write_report, Fail};
use ctp::pipeline::SolveOptions;
use ctp::plot::html::write_report_page;

/// The options of `ctp compare`.
#[derive(clap::Args)]
pub struct CompareArgs {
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
}

/// `ctp compare`.
pub fn run(a: CompareArgs) -> Result<(), Fail> {
    let CompareArgs {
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
    } = a;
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
    let rep =
        ctp::compare::compare_formulations(&scs, &formulations, &solvers, &cs, &base, &mut |l| {
            eprintln!("== {l}")
        })?;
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
