//! `ctp check`: the independent check of a solution file
//! (docs/verification.md) against the terms the scenario declares.
//!
//! A file records the terms it was solved with. A term the scenario does
//! not declare is Rust code of the program that solved it, which this
//! binary cannot run: everything else is checked, each such term is named
//! as not checked, and the exit code says so (3: everything checked holds,
//! some terms are not checked). Its cost enters the objective comparison as
//! the producing program's own record (`check.objective_terms` of the
//! file), said as such; without that record the objective is not compared.

use super::{worst, Fail};
use ctp::kkt::Optimality;
use ctp::output::{
    check_options, figures_table, file_terms, hash_check, load_solution, try_trajectories,
    HashCheck,
};
use ctp::pipeline::{all_terms, SolveOptions};
use ctp::CtpError;
use ctp_model::solution::SolutionFile;
use ctp_model::verify::{check_terms, CheckReport, CostPart};
use ctp_model::Mission;

/// Largest relative difference between a file's objective and the one
/// recomputed from its trajectories that `ctp check` accepts.
const OBJECTIVE_RTOL: f64 = 1e-6;

/// The arguments of `ctp check`.
pub struct Args<'a> {
    pub scenario: &'a str,
    pub solution: &'a str,
    pub json: bool,
    pub collocation: Option<usize>,
    pub parent: Option<&'a str>,
}

/// What `ctp check` says of a term it cannot evaluate.
pub fn unchecked_line(term: &str) -> String {
    format!(
        "not checked: term `{term}` is Rust code of another program; check it through the library (`ctp_model::verify::check_terms` with the term in the `TermSet`, docs/terms.md)"
    )
}

/// The objective comparison: the recomputed J of the checked terms, plus
/// the unchecked terms' costs as the file records them.
enum Objective {
    /// Compared: the unchecked terms' cost from the file (0 without any).
    Compared { unchecked_cost: f64, total: f64 },
    /// Not compared: why.
    NotCompared(String),
}

/// The costs by term the producing program recorded in the file.
fn recorded_costs(sol: &SolutionFile) -> Option<Vec<CostPart>> {
    let parts = sol.extra.get("check")?.get("objective_terms")?;
    serde_json::from_value(parts.clone()).ok()
}

fn objective(rep: &CheckReport, sol: &SolutionFile, unchecked: &[String]) -> Objective {
    if unchecked.is_empty() {
        return Objective::Compared {
            unchecked_cost: 0.0,
            total: rep.objective,
        };
    }
    match recorded_costs(sol) {
        Some(parts) => {
            // (+ 0.0: the empty sum is -0.0)
            let unchecked_cost = parts
                .iter()
                .filter(|c| unchecked.contains(&c.term))
                .map(|c| c.value)
                .sum::<f64>()
                + 0.0;
            Objective::Compared {
                unchecked_cost,
                total: rep.objective + unchecked_cost,
            }
        }
        None => Objective::NotCompared(
            "the file records no costs by term (`check.objective_terms`), and the unchecked terms may be costs".into(),
        ),
    }
}

pub fn run(a: Args) -> Result<(), Fail> {
    let sc = super::load_scenario(a.scenario)?;
    let (sc, junction, replan_terms) =
        super::replan_cli::scenario_for_check(sc, a.solution, a.parent)?;
    let sol = load_solution(&sc, a.solution)?;
    let mission = Mission::from_scenario(&sc);
    let traj = try_trajectories(&mission, &sol).map_err(CtpError::from)?;
    if a.collocation == Some(0) {
        return Err(Fail::Input(CtpError::Usage(
            "--collocation must be at least 1".into(),
        )));
    }
    // the built-in terms and the scenario's are checked; a term the file
    // was solved with beyond those is named as not checked
    // (a re-plan's own terms, the flown part of its objective, included)
    let opts = SolveOptions {
        terms: replan_terms,
        ..SolveOptions::default()
    };
    let terms = all_terms(&sc, &mission, &opts)?;
    let replan_terms = opts.terms;
    let known = terms.names();
    let unchecked: Vec<String> = file_terms(&sol)
        .unwrap_or_default()
        .into_iter()
        .filter(|t| !known.contains(t))
        .collect();
    let rep = check_terms(
        &mission,
        &terms,
        &traj,
        &check_options(&mission, &sol, a.collocation),
    );
    // what fails the check besides the trajectory conditions
    let mut failures = Vec::new();
    let objective = objective(&rep, &sol, &unchecked);
    if let Objective::Compared { total, .. } = objective {
        let gap = (total - sol.objective).abs();
        if gap.is_nan() || gap > OBJECTIVE_RTOL * total.abs().max(1.0) {
            failures.push(format!(
                "objective: the file says {} but the trajectories give {total} (difference {gap:.3e}, tolerance {OBJECTIVE_RTOL:.0e} relative)",
                sol.objective
            ));
        }
    }
    match hash_check(&sc, &sol) {
        HashCheck::Matches => {}
        HashCheck::Missing => eprintln!(
            "ctp: note: the solution file has no `{}` key, so it cannot say for which scenario content it was computed (checked against {} as given)",
            ctp_model::solution::SCENARIO_HASH_KEY,
            a.scenario
        ),
        HashCheck::Differs { file, scenario: own } => failures.push(format!(
            "{}: the solution was computed for another content of scenario {:?} (file {file}, {} is {own}): re-solve, or check against the scenario file it was solved for",
            ctp_model::solution::SCENARIO_HASH_KEY,
            sc.name,
            a.scenario
        )),
    }
    // first-order optimality of the final NLP with the file's multipliers
    // (ctp_pipeline::kkt); its NLP needs every term the file was solved with
    let optimality = if unchecked.is_empty() {
        ctp::kkt::optimality(&sc, &sol, &traj, &replan_terms)
    } else {
        Optimality::NotChecked(
            "the file was solved with terms `ctp check` cannot run, so its final NLP cannot be rebuilt".into(),
        )
    };
    if optimality.holds() == Some(false) {
        failures.push(format!(
            "optimality: {} (the trajectories are not a first-order stationary point of their final NLP with the file's multipliers)",
            optimality.line()
        ));
    }
    if a.json {
        print_json(&rep, &unchecked, &objective, &optimality);
    } else {
        print_text(&rep, &sol, &unchecked, &objective, &optimality);
    }
    if let Some(j) = &junction {
        if !a.json {
            println!(
                "junction with the parent (rel.)  position {:.1e}, velocity {:.1e}, acceleration {:.1e} (tolerance {:.0e})",
                j.position, j.velocity, j.acceleration, super::replan_cli::JUNCTION_RTOL
            );
        }
        if j.max().is_nan() || j.max() > super::replan_cli::JUNCTION_RTOL {
            failures.push(format!(
                "junction: the re-plan of {} starts {:.1e} (relative) away from its parent's state",
                j.worst_vehicle,
                j.max()
            ));
        }
    }
    verdict(&rep, failures, &unchecked, &objective, a.json)
}

/// Exit 1 on any failure, else 3 when something was not checked, else 0.
fn verdict(
    rep: &CheckReport,
    mut failures: Vec<String>,
    unchecked: &[String],
    objective: &Objective,
    json: bool,
) -> Result<(), Fail> {
    if !rep.holds() {
        failures.push(format!(
            "{} violated condition(s), worst:\n{}",
            rep.violations.len(),
            worst(&rep.violations, 8)
        ));
    }
    if !failures.is_empty() {
        return Err(Fail::NotSolved(format!(
            "check fails: {}",
            failures.join("\n  ")
        )));
    }
    if unchecked.is_empty() {
        if !json {
            println!("check holds");
        }
        return Ok(());
    }
    let mut not = vec![format!(
        "term(s) {}",
        unchecked
            .iter()
            .map(|t| format!("`{t}`"))
            .collect::<Vec<_>>()
            .join(", ")
    )];
    if let Objective::NotCompared(_) = objective {
        not.push("the objective".into());
    }
    Err(Fail::Unchecked(format!(
        "check holds for everything checked; not checked: {}",
        not.join(" and ")
    )))
}

fn print_json(
    rep: &CheckReport,
    unchecked: &[String],
    objective: &Objective,
    optimality: &Optimality,
) {
    let mut v = serde_json::to_value(rep).expect("report serializes");
    v["optimality"] = serde_json::to_value(optimality).expect("optimality serializes");
    if !unchecked.is_empty() {
        v["unchecked_terms"] = serde_json::json!(unchecked);
        v["unchecked_cost_from_file"] = match objective {
            Objective::Compared { unchecked_cost, .. } => serde_json::json!(unchecked_cost),
            Objective::NotCompared(_) => serde_json::Value::Null,
        };
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&v).expect("report serializes")
    );
}

fn print_text(
    rep: &CheckReport,
    sol: &SolutionFile,
    unchecked: &[String],
    objective: &Objective,
    optimality: &Optimality,
) {
    println!("{}", figures_table(rep));
    match objective {
        _ if unchecked.is_empty() => {
            println!("objective J (recomputed)         {:.6}", rep.objective)
        }
        Objective::Compared {
            unchecked_cost,
            total,
        } => println!(
            "objective J (recomputed)         {total:.6} ({:.6} recomputed from the checked terms + {unchecked_cost:.6} of the unchecked terms, as the file records them)",
            rep.objective
        ),
        Objective::NotCompared(why) => println!(
            "objective J (recomputed)         not compared: {why} ({:.6} from the checked terms)",
            rep.objective
        ),
    }
    println!("objective J (in the file)        {:.6}", sol.objective);
    println!("minimum pairwise separation      {}", rep.separation_line());
    println!(
        "largest violation, {}x grid      {:.3e} (tolerance {:.1e})",
        rep.refinement, rep.max_violation, rep.tolerance
    );
    println!(
        "forward-integration deviation    {:.3e} m (tolerance {} m)",
        rep.max_integration_deviation_m, rep.integration_tolerance_m
    );
    println!("{}", between_samples(rep));
    let scope = if unchecked.is_empty() {
        "holds (every row on the fine grids and at their continuous minima, boundary and timing, objective, integration)"
    } else {
        "holds for the terms checked (every row on the fine grids and at their continuous minima, boundary and timing, integration)"
    };
    println!(
        "feasibility                      {}",
        if rep.holds() {
            scope
        } else {
            "FAILS (worst rows below)"
        }
    );
    for t in unchecked {
        println!("{}", unchecked_line(t));
    }
    println!("optimality                       {}", optimality.line());
}

/// The options of `ctp check`.
#[derive(clap::Args)]
pub struct CheckArgs {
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

/// `ctp check` from its command line.
pub fn run_args(a: CheckArgs) -> Result<(), Fail> {
    run(Args {
        scenario: &a.scenario,
        solution: &a.solution,
        json: a.json,
        collocation: a.collocation,
        parent: a.parent.as_deref(),
    })
}
