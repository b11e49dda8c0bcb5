//! Solution files and the figures table.

use crate::pipeline::SolveReport;
use ctp_model::bspline::Spline;
use ctp_model::scenario::Scenario;
use ctp_model::solution::{SolutionError, SolutionFile, VehicleSolution};
use ctp_model::verify::{CheckOptions, CheckReport};
use ctp_model::{Mission, Trajectory};
use ctp_solvers::IterRecord;
use serde_json::json;

/// Samples per vehicle written with a solution.
pub const SAMPLES: usize = 201;

/// Sampled states and controls of one trajectory (true time).
pub fn samples(t: &Trajectory, g: f64, n: usize) -> serde_json::Value {
    let mut cols: [Vec<f64>; 10] = Default::default();
    for i in 0..n {
        let tau = i as f64 / (n - 1) as f64;
        let s = t.state(tau, g);
        let vals = [
            tau * t.duration,
            s.pos[0],
            s.pos[1],
            s.pos[2],
            s.v,
            s.gamma,
            s.psi,
            s.mu(),
            s.n_x,
            s.n_h(),
        ];
        for (c, v) in cols.iter_mut().zip(vals) {
            c.push(v);
        }
    }
    let [t_s, x, y, h, v, gamma, psi, mu, n_x, n_h] = cols;
    json!({"units": "SI: s, m, m/s, rad, g", "t": t_s, "x": x, "y": y, "h": h, "v": v,
           "gamma": gamma, "psi": psi, "mu": mu, "n_x": n_x, "n_h": n_h})
}

/// The interchange file of a pipeline result, with sampled states and
/// controls, the figures, the iteration history, the terms solved with and
/// the content hash of the scenario (`scenario_sha256`) as extra keys.
pub fn solution_file(report: &SolveReport) -> SolutionFile {
    let g = report.mission.g;
    let vehicles = report
        .trajectories
        .iter()
        .map(|t| {
            let mut v = VehicleSolution::new(
                t.name.clone(),
                t.duration,
                3,
                t.spline.knots.as_slice().to_vec(),
                t.spline.control_points.clone(),
            );
            v.extra.insert("samples".into(), samples(t, g, SAMPLES));
            v
        })
        .collect();
    let mut extra = serde_json::Map::new();
    extra.insert("solver".into(), json!(report.solver));
    extra.insert("status".into(), json!(report.status));
    extra.insert("verdict".into(), json!(report.verdict()));
    // the terms the solution was solved with: `ctp check` refuses a file
    // whose terms it does not know
    extra.insert("terms".into(), json!(report.terms));
    extra.insert(
        "check".into(),
        serde_json::to_value(&report.check).unwrap_or_default(),
    );
    extra.insert(
        "stages".into(),
        serde_json::to_value(&report.stages).unwrap_or_default(),
    );
    extra.insert("refinement_points".into(), json!(report.refinement_points));
    // the grid of the objective's trapezoid and of the 20x check
    extra.insert(
        "collocation_intervals".into(),
        json!(report.check.collocation_intervals),
    );
    extra.insert("formulation".into(), json!(report.formulation));
    if let Some(c) = &report.collocation {
        // the raw node solution of a collocation solve (SI; controls
        // (A, n_x, B) = (n_h cos mu, n_x, n_h sin mu)); the splines above
        // are fitted to it
        extra.insert(
            "collocation".into(),
            serde_json::to_value(c).unwrap_or_default(),
        );
    }
    extra.insert(
        ctp_model::solution::SCENARIO_HASH_KEY.into(),
        json!(report.scenario_hash),
    );
    // the final NLP's nonzero multipliers by row name: a warm start for
    // `ctp solve --init` and `ctp replan`
    extra.insert(
        "multipliers".into(),
        serde_json::to_value(&report.multipliers).unwrap_or_default(),
    );
    // the final NLP's refinement points: with the multipliers, what
    // `ctp check` rebuilds that NLP from for its KKT residual
    extra.insert(
        "refinement".into(),
        serde_json::to_value(&report.refinement).unwrap_or_default(),
    );
    SolutionFile {
        scenario: report.mission.name.clone(),
        objective: report.check.objective,
        vehicles,
        extra,
    }
}

/// Trajectories of a solution file in the mission's vehicle order, each on
/// the file's own knot vector (any clamped cubic vector, not only the
/// uniform one ctp writes). The error names the vehicle whose name or knots
/// do not fit (none after [`SolutionFile::validate_against`]).
pub fn try_trajectories(
    mission: &Mission,
    sol: &SolutionFile,
) -> Result<Vec<Trajectory>, SolutionError> {
    mission
        .vehicles
        .iter()
        .map(|v| {
            let s = sol.vehicle(&v.name).ok_or_else(|| SolutionError::Invalid {
                path: "vehicles".into(),
                message: format!("no vehicle {:?}", v.name),
            })?;
            let spline: Spline = s.spline().map_err(|e| SolutionError::Invalid {
                path: format!("vehicles[{}].knots", v.name),
                message: e.to_string(),
            })?;
            Ok(Trajectory {
                name: v.name.clone(),
                duration: s.duration_s,
                spline,
            })
        })
        .collect()
}

/// [`try_trajectories`] of a file validated against the mission's scenario.
///
/// # Panics
/// If the file was not validated ([`load_solution`] validates).
pub fn trajectories(mission: &Mission, sol: &SolutionFile) -> Vec<Trajectory> {
    try_trajectories(mission, sol).expect("solution validated against the scenario")
}

/// How a solution file's scenario hash compares with the scenario.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HashCheck {
    /// The file was written for exactly this scenario content.
    Matches,
    /// The file carries no hash (not written by ctp, or by an older ctp).
    Missing,
    /// The file was written for another scenario content.
    Differs {
        /// The file's hash.
        file: String,
        /// The scenario's hash.
        scenario: String,
    },
}

/// Compare the file's `scenario_sha256` with the scenario's content hash.
pub fn hash_check(scenario: &Scenario, sol: &SolutionFile) -> HashCheck {
    match sol.scenario_hash() {
        None => HashCheck::Missing,
        Some(h) => {
            let own = scenario.content_hash();
            if h == own {
                HashCheck::Matches
            } else {
                HashCheck::Differs {
                    file: h.to_string(),
                    scenario: own,
                }
            }
        }
    }
}

/// The iteration histories of a solution file's stages (the `stages` key
/// that `ctp solve` writes), one list per stage, read leniently: a number
/// the writer could not store (NaN becomes JSON `null`, e.g. the ALM's
/// iteration-0 dual infeasibility) reads as NaN. `Err` says why there is
/// no history.
pub fn stage_histories(sol: &SolutionFile) -> Result<Vec<Vec<IterRecord>>, String> {
    let stages = sol
        .extra
        .get("stages")
        .ok_or("the file has no `stages` key (not written by `ctp solve`)")?
        .as_array()
        .ok_or("`stages` is not a list")?;
    let num =
        |r: &serde_json::Value, k: &str| r.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let mut out = Vec::with_capacity(stages.len());
    for (i, st) in stages.iter().enumerate() {
        let h = st
            .get("history")
            .and_then(|h| h.as_array())
            .ok_or_else(|| format!("stages[{i}] has no `history` list"))?;
        let mut recs = Vec::with_capacity(h.len());
        for (k, r) in h.iter().enumerate() {
            let iter = r
                .get("iter")
                .and_then(|v| v.as_u64())
                .ok_or_else(|| format!("stages[{i}].history[{k}] has no iteration number"))?;
            recs.push(IterRecord {
                iter: iter as usize,
                objective: num(r, "objective"),
                primal_infeasibility: num(r, "primal_infeasibility"),
                dual_infeasibility: num(r, "dual_infeasibility"),
                step_length: num(r, "step_length"),
                penalty: num(r, "penalty"),
                elapsed_s: num(r, "elapsed_s"),
            });
        }
        out.push(recs);
    }
    if out.iter().all(|h| h.is_empty()) {
        return Err("the file's stages carry no iteration records".into());
    }
    Ok(out)
}

/// Check options for a solution file: the scenario's grid, unless the file
/// says which collocation grid it was solved on (`collocation_intervals`,
/// written by `ctp solve`) or `collocation` overrides both.
pub fn check_options(
    mission: &Mission,
    sol: &SolutionFile,
    collocation: Option<usize>,
) -> CheckOptions {
    let mut o = CheckOptions::for_mission(mission);
    let from_file = sol
        .extra
        .get("collocation_intervals")
        .and_then(|v| v.as_u64())
        .filter(|&n| n > 0)
        .map(|n| n as usize);
    if let Some(n) = collocation.or(from_file) {
        o.collocation_intervals = n;
    }
    o
}

/// Load and validate a solution against a scenario.
pub fn load_solution(scenario: &Scenario, path: &str) -> Result<SolutionFile, crate::CtpError> {
    let sol = SolutionFile::load(path)?;
    sol.validate_against(scenario)?;
    Ok(sol)
}

/// The terms a solution file says it was solved with (`terms`), if any.
pub fn file_terms(sol: &SolutionFile) -> Option<Vec<String>> {
    sol.extra
        .get("terms")
        .and_then(|v| serde_json::from_value::<Vec<String>>(v.clone()).ok())
}

/// The objective by cost term, as markdown.
pub fn objective_table(check: &CheckReport) -> String {
    let mut s = String::from("| cost term | vehicle | value |\n|---|---|---:|\n");
    for c in &check.objective_terms {
        s += &format!("| {} | {} | {:.6} |\n", c.term, c.vehicle, c.value);
    }
    s
}

/// The figures table of MODEL.md as markdown.
pub fn figures_table(check: &CheckReport) -> String {
    let mut s = String::from("| vehicle | T (s) | Gamma (s) | mean detection | damage probability |\n|---|---:|---:|---:|---:|\n");
    for v in &check.vehicles {
        s += &format!(
            "| {} | {:.2} | {:.2} | {:.4} | {:.4} |\n",
            v.name, v.arrival_s, v.gamma_s, v.mean_detection, v.damage
        );
    }
    s
}

/// The per-solve summary lines.
pub fn summary(report: &SolveReport) -> String {
    let c = &report.check;
    format!(
        "objective J                      {:.6}\n\
         minimum pairwise separation      {}\n\
         largest violation, 20x grid      {:.3e} (scaled: km, 100 m/s, rad, g)\n\
         forward-integration deviation    {:.3e} m\n\
         refinement points added          {}\n\
         iterations                       {}\n\
         solve time                       {:.3} s\n\
         stages                           {}\n\
         status                           {}\n",
        c.objective,
        c.separation_line(),
        c.max_violation,
        c.max_integration_deviation_m,
        report.refinement_points,
        report.iterations(),
        report.solve_time_s,
        report
            .stages
            .iter()
            .map(|s| format!(
                "{} N_c={}: {} ({} it)",
                s.kind, s.collocation_intervals, s.status, s.iterations
            ))
            .collect::<Vec<_>>()
            .join("; "),
        report.verdict(),
    )
}
