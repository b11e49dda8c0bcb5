//! `ctp replan`, `ctp solve --init` and the re-plan part of `ctp check`.

use super::{create_parent, load_scenario, parse_options, worst, write_figures, Fail};
use ctp::output::{figures_table, load_solution, summary, try_trajectories};
use ctp::pipeline::SolveOptions;
use ctp::pipeline::{Init, Multipliers};
use ctp::replan::{check_replan, file_sha256, junction, Event, JunctionReport, ReplanRecord};
use ctp::CtpError;
use ctp_model::declare::TermSet;
use ctp_model::scenario::Scenario;
use ctp_model::solution::SolutionFile;
use ctp_model::Mission;

/// The largest relative junction mismatch `ctp check` accepts: the initial
/// rows hold within the solve's feasibility tolerance (1e-6 in scaled
/// units: km for positions, 100 m/s for speeds, rad and g for angles and
/// controls), which leaves relative mismatches of about 1e-7 in position
/// and 1e-6 in velocity and acceleration.
pub const JUNCTION_RTOL: f64 = 1e-5;

fn io(path: &str, source: std::io::Error) -> CtpError {
    CtpError::Io {
        path: path.to_string(),
        source,
    }
}

/// The warm start of `ctp solve --init FILE`: the file's trajectories (any
/// clamped cubic knots: re-fitted onto the scenario's) and its multipliers
/// by row name when it has them.
pub fn load_init(sc: &Scenario, path: &str) -> Result<Init, CtpError> {
    let sol = load_solution(sc, path)?;
    let mission = Mission::from_scenario(sc);
    let trajectories = try_trajectories(&mission, &sol)?;
    Ok(Init {
        trajectories,
        multipliers: multipliers_of(&sol, path)?,
    })
}

/// The `multipliers` of a solution file, if it has them.
pub fn multipliers_of(sol: &SolutionFile, path: &str) -> Result<Option<Multipliers>, CtpError> {
    sol.extra
        .get("multipliers")
        .map(|v| {
            serde_json::from_value(v.clone()).map_err(|e| {
                CtpError::Usage(format!(
                    "{path}: `multipliers` is not a multiplier record: {e}"
                ))
            })
        })
        .transpose()
}

/// Events from `--event FILE`s: each file holds one event object or an
/// array of them.
pub fn load_events(paths: &[String]) -> Result<Vec<Event>, CtpError> {
    let mut out = Vec::new();
    for p in paths {
        let text = std::fs::read_to_string(p).map_err(|e| io(p, e))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| CtpError::Usage(format!("{p}: not JSON: {e}")))?;
        let items = match v {
            serde_json::Value::Array(a) => a,
            other => vec![other],
        };
        for (i, item) in items.into_iter().enumerate() {
            let e: Event = serde_json::from_value(item).map_err(|e| {
                CtpError::Usage(format!(
                    "{p}: event {}: {e} (kinds: threat, no_fly_zone, target_moved, aircraft_lost, timing, measured_state)",
                    i + 1
                ))
            })?;
            out.push(e);
        }
    }
    Ok(out)
}

/// The parent plan of `ctp replan`: its file bytes' hash, trajectories and
/// multipliers.
pub fn load_parent(
    sc: &Scenario,
    path: &str,
) -> Result<(String, Vec<ctp_model::Trajectory>, Option<Multipliers>), CtpError> {
    let bytes = std::fs::read(path).map_err(|e| io(path, e))?;
    let init = load_init(sc, path)?;
    Ok((file_sha256(&bytes), init.trajectories, init.multipliers))
}

/// For `ctp check`: the scenario a file is to be checked against — the
/// given one, or, for a re-plan (a `replan` record), the one re-derived
/// from the record and `--parent` — the junction of a re-plan, and the
/// terms a re-plan adds to the scenario's (its objective over the whole
/// flight, [`ctp::replan_cost`]).
pub fn scenario_for_check(
    sc: Scenario,
    solution: &str,
    parent: Option<&str>,
) -> Result<(Scenario, Option<JunctionReport>, TermSet), CtpError> {
    let text = std::fs::read_to_string(solution).map_err(|e| io(solution, e))?;
    let sol = SolutionFile::from_json_str(&text)?;
    let Some(rec) = sol.extra.get("replan") else {
        if parent.is_some() {
            return Err(CtpError::Usage(format!(
                "--parent: {solution} is not a re-plan (it has no `replan` record)"
            )));
        }
        return Ok((sc, None, TermSet::default()));
    };
    let rec: ReplanRecord = serde_json::from_value(rec.clone()).map_err(|e| {
        CtpError::Usage(format!("{solution}: `replan` is not a re-plan record: {e}"))
    })?;
    let Some(parent) = parent else {
        return Err(CtpError::Usage(format!(
            "{solution} re-plans the plan {} at t = {} s: give that plan with --parent PLAN.json",
            rec.parent_sha256, rec.at_s
        )));
    };
    let bytes = std::fs::read(parent).map_err(|e| io(parent, e))?;
    let psol = load_solution(&sc, parent)?;
    let ptraj = try_trajectories(&Mission::from_scenario(&sc), &psol)?;
    let derived = check_replan(&sc, &rec, &bytes, &ptraj)?;
    let new = load_solution(&derived.scenario, solution)?;
    let ntraj = try_trajectories(&Mission::from_scenario(&derived.scenario), &new)?;
    let j = junction(&derived.junction, &ntraj);
    Ok((derived.scenario, Some(j), derived.terms))
}

/// The options of `ctp replan`.
#[derive(clap::Args)]
pub struct ReplanArgs {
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
}

/// `ctp replan`.
pub fn run(a: ReplanArgs) -> Result<(), Fail> {
    let ReplanArgs {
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
    } = a;
    let t0 = std::time::Instant::now();
    let sc = load_scenario(&scenario)?;
    let (sha, parent, multipliers) = load_parent(&sc, &plan)?;
    let events = load_events(&event)?;
    let derived = ctp::replan::derive(&sc, &parent, multipliers.as_ref(), &sha, at, &events)?;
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
        println!("the parent's remainder meets the new mission (the re-plan improves on it)");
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
