//! The solve pipeline: scenario -> Problem 4 -> multiresolution solves ->
//! fine-grid refinement -> independent check.

use crate::CtpError;
use ctp_autodiff::{Nlp, Problem};
use ctp_model::collocation::{CollocationProblem, CollocationSolution};
use ctp_model::scenario::Scenario;
use ctp_model::verify::{check, refinement_points, CheckOptions, CheckReport};
use ctp_model::{Mission, Problem1, Problem4, Trajectory};
use ctp_solvers::{backend, IterRecord, Outcome, Settings, Status, WarmStart};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::time::Instant;

/// Which transcription of the mission is solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Formulation {
    /// Problem 4: B-spline flat outputs (the paper's method).
    #[default]
    Flat,
    /// Problem 2 by trapezoidal direct collocation (the baseline,
    /// [`ctp_model::collocation`]).
    Collocation,
}

impl std::fmt::Display for Formulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Formulation::Flat => "flat",
            Formulation::Collocation => "collocation",
        })
    }
}

impl std::str::FromStr for Formulation {
    type Err = CtpError;
    fn from_str(s: &str) -> Result<Self, CtpError> {
        match s {
            "flat" => Ok(Formulation::Flat),
            "collocation" => Ok(Formulation::Collocation),
            _ => Err(CtpError::Usage(format!(
                "unknown formulation `{s}` (flat or collocation)"
            ))),
        }
    }
}

/// What to solve and how.
#[derive(Clone, Debug)]
pub struct SolveOptions {
    /// Flat (Problem 4) or collocation (Problem 2).
    pub formulation: Formulation,
    /// Backend name (`sqp`, `ipopt`, `alm`).
    pub solver: String,
    /// Override the scenario's collocation intervals.
    pub collocation: Option<usize>,
    /// Override the scenario's control points per vehicle.
    pub control_points: Option<usize>,
    /// Solve the coarse grids of `discretization.multiresolution` first.
    pub multiresolution: bool,
    /// Add constraint points where the 20x fine grid is violated, re-solve.
    pub refine: bool,
    /// Limit of refinement rounds.
    pub max_refine_rounds: usize,
    /// Collision rows are kept where two aircraft come closer than
    /// `safety_radius + separation_margin` (m) at the start of a solve
    /// (re-checked after each solve); `f64::INFINITY` keeps every row.
    pub separation_margin: f64,
    /// Backend settings.
    pub settings: Settings,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            formulation: Formulation::Flat,
            solver: "sqp".into(),
            collocation: None,
            control_points: None,
            multiresolution: true,
            refine: true,
            max_refine_rounds: 8,
            separation_margin: 3000.0,
            settings: Settings::default().with_max_iterations(300),
        }
    }
}

/// One NLP solve of the pipeline.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageReport {
    /// `grid` or `refine`.
    pub kind: String,
    /// Collocation intervals.
    pub collocation_intervals: usize,
    /// Path-constraint points added by refinement so far (all vehicles).
    pub extra_points: usize,
    /// NLP size.
    pub variables: usize,
    /// NLP rows.
    pub constraints: usize,
    /// Backend status.
    pub status: Status,
    /// Iterations.
    pub iterations: usize,
    /// Objective.
    pub objective: f64,
    /// Largest row violation at the collocation points.
    pub max_violation: f64,
    /// Wall time of the solve, s.
    pub solve_time_s: f64,
    /// Time in function evaluations, s.
    pub eval_time_s: f64,
    /// Evaluations (objective, gradient, constraints, Jacobian, Hessian).
    pub evaluations: [usize; 5],
    /// Backend message.
    pub message: String,
    /// Iteration history.
    pub history: Vec<IterRecord>,
}

/// The result of the pipeline.
#[derive(Clone, Debug)]
pub struct SolveReport {
    /// The mission solved.
    pub mission: Mission,
    /// Backend.
    pub solver: String,
    /// Status of the last solve (see [`SolveReport::success`] for the
    /// verdict that includes the fine-grid check).
    pub status: Status,
    /// Every stage.
    pub stages: Vec<StageReport>,
    /// Final trajectories.
    pub trajectories: Vec<Trajectory>,
    /// Independent check of the final trajectories.
    pub check: CheckReport,
    /// Refinement points added in total.
    pub refinement_points: usize,
    /// Wall time of all solves, s.
    pub solve_time_s: f64,
    /// Final NLP size: variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
    /// The formulation solved.
    pub formulation: Formulation,
    /// Collocation only: the raw node states and controls of the last
    /// solve (the trajectories are splines fitted to them).
    pub collocation: Option<CollocationSolution>,
}

impl SolveReport {
    /// Converged and the fine-grid check holds.
    pub fn success(&self) -> bool {
        self.status == Status::Converged && self.check.holds()
    }
    /// Iterations over all stages.
    pub fn iterations(&self) -> usize {
        self.stages.iter().map(|s| s.iterations).sum()
    }
}

/// Problem 4 of a scenario with the option overrides applied.
pub fn problem4(scenario: &Scenario, opts: &SolveOptions) -> Result<Problem4, CtpError> {
    let mut mission = Mission::from_scenario(scenario);
    if let Some(m) = opts.control_points {
        mission.discretization.control_points = m;
    }
    if let Some(n) = opts.collocation {
        if n == 0 {
            return Err(CtpError::Usage("--collocation must be at least 1".into()));
        }
        mission.discretization.collocation_intervals = n;
    }
    if opts.separation_margin.is_nan() || opts.separation_margin < 0.0 {
        return Err(CtpError::Usage(format!(
            "--separation-margin must be a non-negative number of metres, got {}",
            opts.separation_margin
        )));
    }
    let d = mission.discretization.clone();
    let mut p4 = Problem1::new(mission)
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)?;
    p4.separation_margin = opts.separation_margin;
    Ok(p4)
}

/// The grids to solve on, coarse to fine.
pub fn grids(p4: &Problem4, multiresolution: bool) -> Vec<usize> {
    let last = p4.discretization.collocation_intervals;
    let mut g: Vec<usize> = if multiresolution {
        p4.discretization
            .multiresolution
            .iter()
            .copied()
            .filter(|&n| n < last)
            .collect()
    } else {
        Vec::new()
    };
    g.push(last);
    g
}

fn stage_report(kind: &str, n_c: usize, extra: usize, nlp: &Problem, out: &Outcome) -> StageReport {
    StageReport {
        kind: kind.into(),
        collocation_intervals: n_c,
        extra_points: extra,
        variables: nlp.num_vars(),
        constraints: nlp.num_cons(),
        status: out.status,
        iterations: out.iterations,
        objective: out.objective,
        max_violation: out.max_violation,
        solve_time_s: out.stats.total_time_s,
        eval_time_s: out.stats.eval_time_s,
        evaluations: [
            out.stats.objective,
            out.stats.gradient,
            out.stats.constraints,
            out.stats.jacobian,
            out.stats.hessian,
        ],
        message: out.message.clone(),
        history: out.history.clone(),
    }
}

/// Multipliers of `prev` mapped by row name onto `next` (0 for new rows).
fn carry_multipliers(prev: &Problem, out: &Outcome, next: &Problem) -> WarmStart {
    let by_name: HashMap<&str, f64> = prev
        .row_specs()
        .iter()
        .zip(&out.lambda)
        .map(|(r, &l)| (r.name.as_str(), l))
        .collect();
    WarmStart {
        lambda: next
            .row_specs()
            .iter()
            .map(|r| by_name.get(r.name.as_str()).copied().unwrap_or(0.0))
            .collect(),
        z: out.z.clone(),
    }
}

/// Run the whole pipeline. `on_stage` is called before each solve with a
/// one-line description (for progress output).
pub fn solve_with(
    scenario: &Scenario,
    opts: &SolveOptions,
    on_stage: &mut dyn FnMut(&str),
) -> Result<SolveReport, CtpError> {
    backend(&opts.solver)?.check_settings(&opts.settings)?;
    if opts.formulation == Formulation::Collocation {
        return solve_collocation(scenario, opts, on_stage);
    }
    let solver = backend(&opts.solver)?;
    let mut p4 = problem4(scenario, opts)?;
    let mut traj = p4.initial_guess();
    let mut last_start = traj.clone();
    let mut stages = Vec::new();
    let t0 = Instant::now();
    let mut last: Option<(Problem, Outcome)> = None;
    for n_c in grids(&p4, opts.multiresolution) {
        p4.set_collocation(n_c);
        let nlp = p4.build(&traj)?;
        on_stage(&format!(
            "grid N_c = {n_c}: {} variables, {} constraints",
            nlp.num_vars(),
            nlp.num_cons()
        ));
        let out = solver.solve(&nlp, &opts.settings, None)?;
        stages.push(stage_report("grid", n_c, 0, &nlp, &out));
        last_start = traj.clone();
        if out.x.iter().all(|v| v.is_finite()) {
            traj = p4.decode(&out.x);
        }
        last = Some((nlp, out));
    }
    let fine = 20 * p4.discretization.collocation_intervals;
    let tol = opts.settings.feasibility_tol.max(1e-6);
    let mut added = 0;
    // After the last grid: add path-constraint points where the 20x fine
    // grid is violated, and collision rows that came within reach of
    // d_safe, and re-solve warm-started, until neither is needed.
    for _ in 0..opts.max_refine_rounds {
        let mut new = 0;
        if opts.refine {
            let points = refinement_points(&p4.mission, &traj, fine, tol);
            new = points
                .iter()
                .enumerate()
                .map(|(j, pts)| p4.add_points(j, pts))
                .sum();
        }
        let margin = p4.separation_margin;
        let had = p4.separation_rows(&last_start, margin);
        let near = p4.separation_rows(&traj, margin / 2.0);
        let sep_new = near.iter().filter(|r| !had.contains(r)).count();
        if new == 0 && sep_new == 0 {
            break;
        }
        added += new;
        let nlp = p4.build(&traj)?;
        on_stage(&format!(
            "refine: +{new} path points ({added} in all), +{sep_new} collision rows in reach, {} constraints",
            nlp.num_cons()
        ));
        let mut settings = opts.settings.clone();
        let warm = last
            .as_ref()
            .map(|(prev, out)| carry_multipliers(prev, out, &nlp));
        settings.warm_start = warm.is_some();
        let out = solver.solve(&nlp, &settings, warm.as_ref())?;
        stages.push(stage_report(
            "refine",
            p4.discretization.collocation_intervals,
            added,
            &nlp,
            &out,
        ));
        last_start = traj.clone();
        if out.x.iter().all(|v| v.is_finite()) {
            traj = p4.decode(&out.x);
        }
        last = Some((nlp, out));
    }
    let solve_time_s = t0.elapsed().as_secs_f64();
    let mission = p4.mission.clone();
    let mut copt = CheckOptions::for_mission(&mission);
    copt.collocation_intervals = p4.discretization.collocation_intervals;
    let rep = check(&mission, &traj, &copt);
    let (nlp, out) = last.expect("at least one grid");
    let status = out.status;
    Ok(SolveReport {
        mission,
        solver: opts.solver.clone(),
        status,
        stages,
        trajectories: traj,
        check: rep,
        refinement_points: added,
        solve_time_s,
        sizes: [
            nlp.num_vars(),
            nlp.num_cons(),
            nlp.jacobian_structure().nnz(),
            nlp.hessian_structure().nnz(),
        ],
        formulation: Formulation::Flat,
        collocation: None,
    })
}

/// The collocation branch of [`solve_with`]: the same grids coarse to fine,
/// each warm-started from the last solution linearly interpolated onto the
/// new nodes; no fine-grid refinement (the rows hold at the nodes, and
/// between nodes the trajectory is whatever spline is fitted to them: the
/// check judges that spline). Then the B-spline fit with the scenario's
/// control points and the same independent check.
fn solve_collocation(
    scenario: &Scenario,
    opts: &SolveOptions,
    on_stage: &mut dyn FnMut(&str),
) -> Result<SolveReport, CtpError> {
    let solver = backend(&opts.solver)?;
    let p4 = problem4(scenario, opts)?;
    let grids = grids(&p4, opts.multiresolution);
    let mission = p4.mission.clone();
    let mut cp = CollocationProblem::new(mission.clone(), grids[0])?;
    let mut sol = cp.initial_guess();
    let mut stages = Vec::new();
    let t0 = Instant::now();
    let mut last: Option<(Problem, Outcome)> = None;
    for &n_c in &grids {
        cp.set_collocation(n_c)?;
        sol = sol.resample(n_c);
        let nlp = cp.build(&sol)?;
        on_stage(&format!(
            "collocation grid N_c = {n_c}: {} variables, {} constraints",
            nlp.num_vars(),
            nlp.num_cons()
        ));
        let out = solver.solve(&nlp, &opts.settings, None)?;
        stages.push(stage_report("grid", n_c, 0, &nlp, &out));
        if out.x.iter().all(|v| v.is_finite()) {
            sol = cp.decode(&out.x);
        }
        last = Some((nlp, out));
    }
    let solve_time_s = t0.elapsed().as_secs_f64();
    let traj = cp.fit_trajectories(&sol, mission.discretization.control_points);
    let mut copt = CheckOptions::for_mission(&mission);
    copt.collocation_intervals = cp.n_c();
    let rep = check(&mission, &traj, &copt);
    let (nlp, out) = last.expect("at least one grid");
    Ok(SolveReport {
        mission,
        solver: opts.solver.clone(),
        status: out.status,
        stages,
        trajectories: traj,
        check: rep,
        refinement_points: 0,
        solve_time_s,
        sizes: [
            nlp.num_vars(),
            nlp.num_cons(),
            nlp.jacobian_structure().nnz(),
            nlp.hessian_structure().nnz(),
        ],
        formulation: Formulation::Collocation,
        collocation: Some(sol),
    })
}

/// [`solve_with`] without progress output.
pub fn solve(scenario: &Scenario, opts: &SolveOptions) -> Result<SolveReport, CtpError> {
    solve_with(scenario, opts, &mut |_| {})
}
