//! `ctp plot`: the SVG figures ([`ctp::plot`]) and the interactive page of
//! a solution file.

use super::{load_scenario, Fail};
use ctp::output::{hash_check, load_solution, stage_histories, try_trajectories, HashCheck};
use ctp::pipeline::{all_terms, SolveOptions};
use ctp::plot::html::write_html;
use ctp::plot::{write_plots, PlotInput};
use ctp::CtpError;
use ctp_model::Mission;

/// The options of `ctp plot`.
#[derive(clap::Args)]
pub struct PlotArgs {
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
}

/// `ctp plot`.
pub fn run(a: PlotArgs) -> Result<(), Fail> {
    let PlotArgs {
        scenario,
        solution,
        out,
        html,
    } = a;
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
