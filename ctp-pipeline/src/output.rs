//! Solution files and the figures table.

use crate::pipeline::SolveReport;
use ctp_model::bspline::Spline;
use ctp_model::scenario::Scenario;
use ctp_model::solution::{SolutionFile, VehicleSolution};
use ctp_model::verify::{CheckOptions, CheckReport};
use ctp_model::{Mission, Trajectory};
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
/// controls, the figures and the iteration history as extra keys.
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
    SolutionFile {
        scenario: report.mission.name.clone(),
        objective: report.check.objective,
        vehicles,
        extra,
    }
}

/// Trajectories of a solution file in the mission's vehicle order.
pub fn trajectories(mission: &Mission, sol: &SolutionFile) -> Vec<Trajectory> {
    mission
        .vehicles
        .iter()
        .map(|v| {
            let s = sol
                .vehicle(&v.name)
                .expect("validated against the scenario");
            Trajectory {
                name: v.name.clone(),
                duration: s.duration_s,
                spline: Spline::new(s.control_points.clone()),
            }
        })
        .collect()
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
         minimum pairwise separation      {:.1} m\n\
         largest violation, 20x grid      {:.3e} (scaled: km, 100 m/s, rad, g)\n\
         forward-integration deviation    {:.3e} m\n\
         refinement points added          {}\n\
         iterations                       {}\n\
         solve time                       {:.3} s\n\
         stages                           {}\n\
         status                           {}\n",
        c.objective,
        c.min_separation_m,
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
