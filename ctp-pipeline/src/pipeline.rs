//! The solve pipeline, phase by phase: scenario -> Problem 4 with the
//! declared terms (built-in, scenario and user terms) -> multiresolution
//! solves -> refinement of every kind of term on the fine grids ->
//! independent check -> report.
//!
//! Every stage runs under what is left of the run's time limit; every
//! stage's status is reported, and a stage that stopped at a limit makes
//! the run's status say so.

use crate::CtpError;
use ctp_autodiff::{Nlp, Problem};
use ctp_model::collocation::CollocationSolution;
use ctp_model::declare::TermSet;
use ctp_model::scenario::Scenario;
use ctp_model::verify::{
    check_terms, pair_refinement_points, refinement_points, CheckOptions, CheckReport,
};
use ctp_model::{Mission, PairPoint, Problem1, Problem4, Trajectory};
use ctp_solvers::{IterRecord, Outcome, Settings, Solver, Status, WarmStart};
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
    /// Add constraint points where the fine grids are violated, re-solve.
    pub refine: bool,
    /// Limit of refinement rounds.
    pub max_refine_rounds: usize,
    /// Tolerance of the refinement's fine-grid samples, scaled units: a
    /// sample above it gets a row. `None` (the default): the backend's
    /// feasibility tolerance, at least 1e-6. The continuous minima between
    /// the samples are refined at the check's tolerance either way, and
    /// any value up to the check's tolerance still ends in a plan the
    /// check accepts; a re-plan ([`crate::replan::replan`]) uses the
    /// check's tolerance (docs/replanning.md).
    pub refine_tolerance: Option<f64>,
    /// A coarse grid's solve only makes the next grid's start: it stops at
    /// this many iterations, or when its violation is within
    /// `coarse_feasibility_tol` and its scaled stationarity within
    /// `coarse_optimality_tol`. A coarse grid's status is reported but does
    /// not decide the run's (the final grid's and the refinement's do).
    pub coarse_max_iterations: usize,
    /// Optimality tolerance of the coarse grids (at least
    /// `settings.optimality_tol`).
    pub coarse_optimality_tol: f64,
    /// Feasibility tolerance of the coarse grids, scaled units (at least
    /// `settings.feasibility_tol`). Default 1e-2: on scenario 2 (SQP) the
    /// N_c = 25 grid spent 32 of its 50 iterations between violations of
    /// 6e-3 and 8e-7, creeping along the active set, and the default
    /// pipeline took 93 iterations in all; with 1e-2, 45 and the same J
    /// (scenario 1: 66 -> 53; both measured before the multipliers were
    /// carried across grids).
    pub coarse_feasibility_tol: f64,
    /// Pairwise rows are kept where two aircraft come closer than the
    /// term's reach (d_safe) plus `separation_margin` (m) at the start of a
    /// solve (re-checked after each solve); `f64::INFINITY` keeps every row.
    pub separation_margin: f64,
    /// Time limit of the whole run, s: every stage gets what is left (and
    /// at most `settings.time_limit_s`). Default 600 s. The evaluation
    /// budget `settings.budget` is the whole run's too: every stage gets
    /// what the earlier ones left.
    pub time_limit_s: f64,
    /// User terms, added after the mission's built-in terms and the
    /// scenario's expression terms: they get multiresolution, refinement,
    /// the check and the collocation baseline like the built-in ones.
    pub terms: TermSet,
    /// Backend settings.
    pub settings: Settings,
    /// Where `solver` is looked up: the built-in backends by default; a
    /// caller registers its own ([`ctp_solvers::Registry::register`]) to run
    /// them through the whole pipeline.
    pub registry: ctp_solvers::Registry,
    /// Start from these trajectories (and their multipliers by row name)
    /// instead of the straight-line guess: a warm start from an earlier
    /// solution or from a re-plan's remainder ([`crate::replan`]). The
    /// refinement points the start needs on the first grid are added
    /// before its first solve.
    pub init: Option<Init>,
}

/// A warm start of the pipeline: trajectories in the mission's vehicle
/// order, on the scenario's control points, and optionally the
/// multipliers of an earlier solve by row name.
#[derive(Clone, Debug)]
pub struct Init {
    /// One per vehicle, in the mission's order.
    pub trajectories: Vec<Trajectory>,
    /// Multipliers by row name, on their collocation grid.
    pub multipliers: Option<Multipliers>,
}

/// The constraint multipliers of a solve by row name (the sign of
/// [`ctp_solvers::Outcome::lambda`]: Lagrangian `f + lambda^T g`, in the
/// NLP's scaled rows), with the collocation grid the rows sample. Rows
/// whose multiplier is exactly zero are left out.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Multipliers {
    /// Collocation intervals of the rows `name[k]`.
    pub collocation_intervals: usize,
    /// `(row name, multiplier)`, in the NLP's row order.
    pub rows: Vec<(String, f64)>,
}

impl Multipliers {
    /// The nonzero multipliers of `out` on the rows of `nlp`.
    pub fn of(nlp: &Problem, out: &Outcome, n_c: usize) -> Self {
        Self {
            collocation_intervals: n_c,
            rows: nlp
                .row_specs()
                .iter()
                .zip(&out.lambda)
                .filter(|(_, l)| **l != 0.0)
                .map(|(r, l)| (r.name.clone(), *l))
                .collect(),
        }
    }

    /// The multipliers of one named row family on its grid: `base` is a
    /// row name without its `[k]` (e.g. `UCAV1.n_h`); `None` when no row of
    /// that name carries a multiplier.
    pub fn grid(&self, base: &str) -> Option<Vec<f64>> {
        let mut v = vec![0.0; self.collocation_intervals + 1];
        let mut any = false;
        for (name, l) in &self.rows {
            if let Some((b, k)) = on_grid(name) {
                if b == base && k < v.len() {
                    v[k] = *l;
                    any = true;
                }
            } else if name == base {
                return Some(vec![*l]);
            }
        }
        any.then_some(v)
    }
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
            refine_tolerance: None,
            coarse_max_iterations: 100,
            coarse_optimality_tol: 1e-4,
            coarse_feasibility_tol: 1e-2,
            separation_margin: 3000.0,
            time_limit_s: 600.0,
            terms: TermSet::default(),
            settings: Settings::default().with_max_iterations(300),
            registry: ctp_solvers::Registry::builtin(),
            init: None,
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
    /// Constraint points added by refinement so far (all vehicles and
    /// pairs).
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
    /// A coarse grid of the multiresolution strategy, solved to its budget
    /// and tolerance only as the next grid's start: its status does not
    /// decide the run's.
    #[serde(default)]
    pub warm_start_only: bool,
    /// The backend's per-solve counters ([`Outcome::counters`]).
    #[serde(default)]
    pub counters: std::collections::BTreeMap<String, u64>,
}

/// The result of the pipeline.
#[derive(Clone, Debug)]
pub struct SolveReport {
    /// The mission solved.
    pub mission: Mission,
    /// Backend.
    pub solver: String,
    /// Status of the run: [`Status::Converged`] only when every stage
    /// converged; otherwise the status of the first stage that did not
    /// (see [`SolveReport::verdict`]).
    pub status: Status,
    /// Every stage.
    pub stages: Vec<StageReport>,
    /// Final trajectories.
    pub trajectories: Vec<Trajectory>,
    /// Independent check of the final trajectories.
    pub check: CheckReport,
    /// Refinement points added in total.
    pub refinement_points: usize,
    /// Refinement stopped at `max_refine_rounds` with points still to add.
    pub refinement_exhausted: bool,
    /// Pairwise rows of the last solve whose later vehicle, at the final
    /// durations, lies outside the control-point window the rows were built
    /// with (`ctp_model::problems::WindowMiss`): each such row read an
    /// extrapolated piece. A refinement round rebuilds the windows, so this
    /// is 0 unless a round or time limit stopped the run first.
    pub window_misses: usize,
    /// The run's time limit cut a stage short or left stages unsolved.
    pub time_limited: bool,
    /// The run's evaluation budget (`settings.budget`, over all stages)
    /// stopped a stage or left stages unsolved.
    pub budget_limited: bool,
    /// Wall time of all solves, s.
    pub solve_time_s: f64,
    /// Final NLP size: variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
    /// The formulation solved.
    pub formulation: Formulation,
    /// The names of the terms solved with (built-in and user), in order.
    pub terms: Vec<String>,
    /// Content hash of the scenario solved (`Scenario::content_hash`),
    /// written into solution files for `ctp check`.
    pub scenario_hash: String,
    /// Collocation only: the raw node states and controls of the last
    /// solve (the trajectories are splines fitted to them).
    pub collocation: Option<CollocationSolution>,
    /// The final NLP's multipliers by row name (a warm start for a later
    /// solve: [`Init::multipliers`]).
    pub multipliers: Multipliers,
    /// The final NLP's refinement points (with the multipliers, what
    /// `ctp check` rebuilds that NLP from: [`crate::kkt`]).
    pub refinement: crate::kkt::Refinement,
}

impl SolveReport {
    /// Every stage converged and the fine-grid check holds (at its
    /// tolerance, 1e-5 scaled). Refinement that stopped at its round limit
    /// with violations left between the refinement tolerance (the
    /// backend's feasibility tolerance) and the check's is said in the
    /// [`SolveReport::verdict`], but the verified result stands.
    pub fn success(&self) -> bool {
        self.status == Status::Converged && self.check.holds()
    }
    /// Iterations over all stages.
    pub fn iterations(&self) -> usize {
        self.stages.iter().map(|s| s.iterations).sum()
    }
    /// One line saying how the run ended: the status, each stage that did
    /// not converge, refinement left unfinished, and the check.
    pub fn verdict(&self) -> String {
        let mut s = self.status.to_string();
        let not_converged = |warm: bool| -> Vec<String> {
            self.stages
                .iter()
                .enumerate()
                .filter(|(_, st)| st.status != Status::Converged)
                .filter(|(_, st)| decides(&self.stages, st) != warm)
                .map(|(i, st)| {
                    format!(
                        "stage {} ({} N_c={}): {} ({} it)",
                        i + 1,
                        st.kind,
                        st.collocation_intervals,
                        st.status,
                        st.iterations
                    )
                })
                .collect()
        };
        let bad = not_converged(false);
        if !bad.is_empty() {
            s += &format!(" [{}]", bad.join("; "));
        }
        let coarse = not_converged(true);
        if !coarse.is_empty() {
            s += &format!(
                "; coarse grids stopped at their warm-start budget or tolerance [{}]",
                coarse.join("; ")
            );
        }
        if self.time_limited {
            s += ", run time limit reached";
        }
        if self.budget_limited {
            s += ", run evaluation budget used up";
        }
        if let Some(i) = stopped_infeasible(&self.stages) {
            s += &format!(
                ", stopped after stage {} (locally infeasible): no later grid or refinement solved",
                i + 1
            );
        }
        if self.refinement_exhausted {
            s += ", refinement stopped at its round limit with fine-grid points still above the refinement tolerance";
        }
        if self.window_misses > 0 {
            s += &format!(
                ", {} pairwise rows of the last solve read their later vehicle outside its window (the check uses the true positions)",
                self.window_misses
            );
        }
        s += if self.check.holds() {
            ", fine-grid check holds"
        } else {
            ", fine-grid check FAILS"
        };
        s
    }
}

impl SolveReport {
    /// Why the run is not a success, for the end of a failure message:
    /// the worst violations of the check, or, when the check holds, each
    /// deciding stage that did not converge with its backend message; a
    /// run that stopped at a locally infeasible stage ends with that
    /// stage's message (the SQP's names the rows that carry the
    /// infeasibility).
    pub fn failure_cause(&self, n: usize) -> String {
        if !self.check.violations.is_empty() {
            let list: String = self
                .check
                .violations
                .iter()
                .take(n)
                .map(|v| format!("  {}: {} (scaled {:.3e})\n", v.name, v.detail, v.scaled))
                .collect();
            let mut out = format!("worst violations on the fine grid:\n{list}");
            if let Some(i) = stopped_infeasible(&self.stages) {
                let st = &self.stages[i];
                out.push_str(&format!(
                    "stage {} ({} N_c={}) is locally infeasible: {}",
                    i + 1,
                    st.kind,
                    st.collocation_intervals,
                    if st.message.is_empty() {
                        "no message from the backend"
                    } else {
                        &st.message
                    }
                ));
            }
            return out;
        }
        if !self.check.holds() {
            return format!(
                "the check fails without a violated row: objective {}, forward-integration deviation {:.3e} m (tolerance {} m)",
                self.check.objective,
                self.check.max_integration_deviation_m,
                self.check.integration_tolerance_m
            );
        }
        let stops: Vec<String> = self
            .stages
            .iter()
            .enumerate()
            .filter(|(_, st)| st.status != Status::Converged && decides(&self.stages, st))
            .map(|(i, st)| {
                let msg = if st.message.is_empty() {
                    "no message from the backend".to_string()
                } else {
                    st.message.clone()
                };
                format!(
                    "stage {} ({} N_c={}) {}: {msg}",
                    i + 1,
                    st.kind,
                    st.collocation_intervals,
                    st.status
                )
            })
            .collect();
        if stops.is_empty() {
            if self.time_limited {
                "the run's time limit left stages unsolved".into()
            } else if self.budget_limited {
                "the run's evaluation budget left stages unsolved".into()
            } else {
                "every stage converged and the check holds".into()
            }
        } else {
            format!("the fine-grid check holds, but {}", stops.join("; "))
        }
    }
}

/// The index of the last stage when it ended locally infeasible (the
/// pipeline stops there).
fn stopped_infeasible(stages: &[StageReport]) -> Option<usize> {
    stages
        .last()
        .filter(|s| s.status == Status::LocallyInfeasible)
        .map(|_| stages.len() - 1)
}

/// The impossibilities that the fixed initial and terminal data of
/// `mission` show for `terms` ([`ctp_model::statics`]), as an error naming
/// each term, vehicle and bound.
pub fn static_checks(mission: &Mission, terms: &TermSet) -> Result<(), CtpError> {
    let tol = CheckOptions::for_mission(mission).tolerance;
    let found = ctp_model::statics::static_check(mission, terms, tol);
    if found.is_empty() {
        return Ok(());
    }
    let list: Vec<String> = found.iter().map(|x| x.to_string()).collect();
    Err(CtpError::Impossible(list.join("; ")))
}

/// The user's and the scenario's terms for a mission: the scenario's
/// expression terms first, then `opts.terms`.
pub fn user_terms(
    scenario: &Scenario,
    mission: &Mission,
    opts: &SolveOptions,
) -> Result<TermSet, CtpError> {
    let mut t = scenario_terms(scenario, mission)?;
    t.extend(opts.terms.clone());
    Ok(t)
}

/// The expression terms of a scenario file (`terms`).
pub fn scenario_terms(scenario: &Scenario, mission: &Mission) -> Result<TermSet, CtpError> {
    ctp_model::expr::term_set(&scenario.terms, mission).map_err(|e| {
        CtpError::Scenario(ctp_model::scenario::ScenarioError::Invalid {
            path: "terms".into(),
            message: e.to_string(),
        })
    })
}

/// Every term of a solve: the mission's built-in terms, then the user's.
pub fn all_terms(
    scenario: &Scenario,
    mission: &Mission,
    opts: &SolveOptions,
) -> Result<TermSet, CtpError> {
    let mut t = ctp_model::builtin::mission_terms(mission);
    t.extend(user_terms(scenario, mission, opts)?);
    Ok(t)
}

/// The mission of a scenario with the option overrides applied.
pub fn mission(scenario: &Scenario, opts: &SolveOptions) -> Result<Mission, CtpError> {
    // the size limits hold for overrides too
    if opts.control_points.is_some() || opts.collocation.is_some() {
        let d = &scenario.discretization;
        let m = opts.control_points.unwrap_or(d.control_points);
        let n_c = opts.collocation.unwrap_or(d.collocation_intervals);
        scenario
            .check_discretization(m, n_c)
            .map_err(|e| CtpError::Usage(format!("{e} (from --control-points / --collocation)")))?;
    }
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
    if opts.time_limit_s.is_nan() || opts.time_limit_s <= 0.0 {
        return Err(CtpError::Usage(format!(
            "--time-limit must be a positive number of seconds, got {}",
            opts.time_limit_s
        )));
    }
    Ok(mission)
}

/// Problem 4 of a scenario with the option overrides and the user's terms.
pub fn problem4(scenario: &Scenario, opts: &SolveOptions) -> Result<Problem4, CtpError> {
    let mission = mission(scenario, opts)?;
    let terms = user_terms(scenario, &mission, opts)?;
    let d = mission.discretization.clone();
    let mut p4 = Problem1::new(mission)
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)?;
    p4.add_terms(terms)?;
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
        warm_start_only: false,
        counters: out.counters.clone(),
    }
}

/// Multipliers of `prev` (solved on `n_prev` collocation intervals) carried
/// onto `next` (on `n_next`). A row without a grid index (`initial.x`,
/// `timing[..]`, a refinement row `[tau=..]`) takes the multiplier of the
/// row of the same name. A row on the grid, `name[k]` (tau or common time
/// `k / n_next`), takes the multiplier of `name` interpolated linearly at
/// `k n_prev / n_next` between the previous grid's points (a point missing
/// there, such as a screened row, counts as 0), times `n_prev / n_next`:
/// a grid's multipliers sample a measure along tau, so twice the points
/// carry half of it each. New rows get 0; the bound multipliers are kept.
fn carry_multipliers(
    prev: &Problem,
    out: &Outcome,
    n_prev: usize,
    next: &Problem,
    n_next: usize,
) -> WarmStart {
    let rows = prev
        .row_specs()
        .iter()
        .zip(&out.lambda)
        .map(|(r, &l)| (r.name.as_str(), l));
    carry_named(rows, n_prev, next, n_next, out.z.clone())
}

/// [`carry_multipliers`] from multipliers by row name (`rows`, on a grid of
/// `n_prev` intervals) and the bound multipliers `z`.
fn carry_named<'a>(
    rows: impl Iterator<Item = (&'a str, f64)>,
    n_prev: usize,
    next: &Problem,
    n_next: usize,
    z: Vec<f64>,
) -> WarmStart {
    let mut by_name: HashMap<&str, f64> = HashMap::new();
    let mut by_grid: HashMap<&str, Vec<f64>> = HashMap::new();
    for (name, l) in rows {
        match on_grid(name) {
            Some((base, k)) if k <= n_prev => {
                by_grid.entry(base).or_insert_with(|| vec![0.0; n_prev + 1])[k] = l;
            }
            _ => {
                by_name.insert(name, l);
            }
        }
    }
    let lambda = next
        .row_specs()
        .iter()
        .map(|r| match on_grid(&r.name) {
            Some((base, k)) if k <= n_next => by_grid
                .get(base)
                .map_or(0.0, |v| carry_on_grid(v, k, n_next)),
            _ => by_name.get(r.name.as_str()).copied().unwrap_or(0.0),
        })
        .collect();
    WarmStart { lambda, z }
}

/// The refinement points of `p4`'s terms that rows of `m` name: a row
/// `{vehicle}.{row}[tau=x]` of a path term is the row `(x, term, row)` of
/// that vehicle, a row `{term}[{a},{b}][tau=x]` (or `{term}[{a},{b}].{row}[..]`)
/// of a pairwise term the pair point at `frac = x`. Rows of terms or
/// vehicles the problem does not have are left out.
pub fn named_points(
    p4: &Problem4,
    m: &Multipliers,
) -> (Vec<Vec<ctp_model::problems::RefinementRow>>, Vec<PairPoint>) {
    use ctp_model::declare::{pair_label, pair_row_name, row_name, Kind};
    let ms = &p4.mission;
    let mut path: HashMap<String, (usize, usize, usize)> = HashMap::new();
    for (j, v) in ms.vehicles.iter().enumerate() {
        for (ti, term) in p4.terms.vehicle.iter().enumerate() {
            if term.kind() == Kind::Path && term.applies(j) {
                for (ri, r) in term.rows(j).iter().enumerate() {
                    path.insert(row_name(&v.name, &r.name, None), (j, ti, ri));
                }
            }
        }
    }
    let mut pair: HashMap<String, (usize, usize, usize)> = HashMap::new();
    for (ti, term) in p4.terms.pair.iter().enumerate() {
        for j in 0..ms.vehicles.len() {
            for k in j + 1..ms.vehicles.len() {
                if !term.applies(j, k) {
                    continue;
                }
                let label = pair_label(term.name(), &ms.vehicles[j].name, &ms.vehicles[k].name);
                for r in term.rows(j, k) {
                    let full = pair_row_name(&label, term.name(), &r.name, "");
                    pair.insert(full.trim_end_matches("[]").to_string(), (ti, j, k));
                }
            }
        }
    }
    let mut points = vec![Vec::new(); ms.vehicles.len()];
    let mut pairs = Vec::new();
    for (name, _) in &m.rows {
        let Some((base, tau)) = name
            .strip_suffix(']')
            .and_then(|h| h.rsplit_once("[tau="))
            .and_then(|(b, t)| Some((b, t.parse::<f64>().ok()?)))
        else {
            continue;
        };
        if !(tau > 0.0 && tau < 1.0) {
            continue;
        }
        if let Some(&(j, ti, ri)) = path.get(base) {
            if !points[j].contains(&(tau, ti, ri)) {
                points[j].push((tau, ti, ri));
            }
        } else if let Some(&(term, j, k)) = pair.get(base) {
            pairs.push(PairPoint {
                term,
                j,
                k,
                frac: tau,
            });
        }
    }
    (points, pairs)
}

/// `("name", k)` for a row `name[k]` on the grid.
fn on_grid(name: &str) -> Option<(&str, usize)> {
    let head = name.strip_suffix(']')?;
    let (base, k) = head.rsplit_once('[')?;
    k.parse().ok().map(|k| (base, k))
}

/// The multiplier of point `k` of a grid of `n_next` intervals from those
/// of the same row on the previous grid, `v[0..=n_prev]`: linear
/// interpolation at `k n_prev / n_next`, times `n_prev / n_next` (on the
/// same grid exactly `v[k]`).
fn carry_on_grid(v: &[f64], k: usize, n_next: usize) -> f64 {
    let ratio = (v.len() - 1) as f64 / n_next as f64;
    ratio * interpolate_grid(v, k as f64 * ratio)
}

/// `v` (values at the points `0..v.len()` of a grid) linearly interpolated
/// at the fractional index `at` (clamped to the last point).
pub(crate) fn interpolate_grid(v: &[f64], at: f64) -> f64 {
    let n = v.len() - 1;
    let lo = (at.floor() as usize).min(n);
    let hi = (lo + 1).min(n);
    let w = at - lo as f64;
    (1.0 - w) * v[lo] + w * v[hi]
}

/// The threshold of refinement at the continuous minima between the
/// samples: the check's tolerance (a dip within it passes the check), at
/// least the refinement tolerance `tol` of the samples.
fn dip_tolerance(mission: &Mission, tol: f64) -> f64 {
    CheckOptions::for_mission(mission).tolerance.max(tol)
}

/// The run's clock and evaluation budget: what is left of the time limit
/// and of `settings.budget` for the next stage.
struct Clock {
    t0: Instant,
    limit_s: f64,
    limited: bool,
    started: bool,
    /// Evaluations of the stages so far (`EvalBudget::KINDS` order).
    used: [usize; 5],
    /// A count of the run's evaluation budget is used up.
    budget_spent: bool,
}

impl Clock {
    fn new(limit_s: f64) -> Self {
        Self {
            t0: Instant::now(),
            limit_s,
            limited: false,
            started: false,
            used: [0; 5],
            budget_spent: false,
        }
    }
    /// Settings for the next stage (its time limit cut to what is left, its
    /// evaluation budget what the earlier stages left), or `None` when
    /// nothing is left of either.
    /// The first stage always runs (with at least a nanosecond), so that a
    /// run has a result to report even under an absurd limit.
    fn stage_settings(&mut self, base: &Settings) -> Option<Settings> {
        let left = self.limit_s - self.t0.elapsed().as_secs_f64();
        if left <= 0.0 {
            self.limited = true;
        }
        let budget = base.budget.remaining(&self.used);
        if budget.limits().contains(&Some(0)) {
            self.budget_spent = true;
        }
        if (self.limited || self.budget_spent) && self.started {
            return None;
        }
        self.started = true;
        let mut s = base.clone();
        if left < s.time_limit_s {
            s.time_limit_s = left.max(1e-9);
        }
        s.budget = budget;
        Some(s)
    }
    fn record(&mut self, out: &Outcome) {
        if out.status == Status::TimeLimit {
            self.limited = true;
        }
        if out.status == Status::EvaluationLimit {
            self.budget_spent = true;
        }
        for (u, c) in self.used.iter_mut().zip(out.stats.counts()) {
            *u += c;
        }
    }
    /// What a skipped stage says.
    fn skipped(&self) -> &'static str {
        if self.limited {
            "skipped, the run's time limit is spent"
        } else {
            "skipped, the run's evaluation budget is used up"
        }
    }
    /// The status of a run whose deciding stages all converged but which
    /// left stages unsolved: at the time limit or the evaluation budget.
    fn limit_status(&self) -> Option<Status> {
        if self.limited {
            Some(Status::TimeLimit)
        } else if self.budget_spent {
            Some(Status::EvaluationLimit)
        } else {
            None
        }
    }
    fn elapsed(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
}

/// Whether `stage` decides the run's status: every stage but a coarse grid
/// (`warm_start_only`), and a coarse grid too when no other stage ran.
fn decides(stages: &[StageReport], stage: &StageReport) -> bool {
    !stage.warm_start_only || stages.iter().all(|s| s.warm_start_only)
}

/// The status of a run: converged only when every stage that decides
/// converged (the final grid and the refinement; a coarse grid only when
/// the run never got past it), else the first such stage's status that is
/// not; a run cut by the time limit (or the evaluation budget) before its
/// stages were all solved, or before its final grid, says `time limit`
/// (`evaluation limit`).
fn run_status(stages: &[StageReport], limit: Option<Status>) -> Status {
    // only coarse grids ran: the limit that cut the run before its final
    // grid is the reason, not a coarse grid's warm-start budget
    if let Some(l) = limit.filter(|_| stages.iter().all(|s| s.warm_start_only)) {
        return l;
    }
    match stages
        .iter()
        .filter(|s| decides(stages, s))
        .find(|s| s.status != Status::Converged)
    {
        Some(s) => s.status,
        None => limit.unwrap_or(Status::Converged),
    }
}

/// The state of a flat run between its phases.
struct FlatRun<'a> {
    opts: &'a SolveOptions,
    solver: std::sync::Arc<dyn Solver>,
    p4: Problem4,
    clock: Clock,
    on_stage: &'a mut dyn FnMut(&str),
    /// The current trajectories (the last finite solution, or the start).
    traj: Vec<Trajectory>,
    /// The start of the last solve (where its pairwise rows were chosen).
    last_start: Vec<Trajectory>,
    stages: Vec<StageReport>,
    /// The last solve's NLP and outcome, and its collocation intervals.
    last: Option<(Problem, Outcome, usize)>,
    /// The last solve's pairwise rows that its solution evaluates outside
    /// their window (the durations moved from `last_start`'s).
    misses: Vec<ctp_model::problems::WindowMiss>,
    added: usize,
    exhausted: bool,
    scenario_hash: String,
}

impl<'a> FlatRun<'a> {
    /// A run of `p4` from `traj`, before its first stage.
    fn new(
        opts: &'a SolveOptions,
        solver: std::sync::Arc<dyn Solver>,
        p4: Problem4,
        traj: Vec<Trajectory>,
        on_stage: &'a mut dyn FnMut(&str),
        scenario: &Scenario,
    ) -> Self {
        FlatRun {
            opts,
            solver,
            clock: Clock::new(opts.time_limit_s),
            on_stage,
            last_start: traj.clone(),
            traj,
            p4,
            stages: Vec::new(),
            last: None,
            misses: Vec::new(),
            added: 0,
            exhausted: false,
            scenario_hash: scenario.content_hash(),
        }
    }

    /// One NLP solve around the current trajectories; `None` when the
    /// time limit left nothing for it.
    fn stage(
        &mut self,
        kind: &str,
        describe: String,
        warm: bool,
        coarse: bool,
    ) -> Result<Option<()>, CtpError> {
        let Some(mut settings) = self.clock.stage_settings(&self.opts.settings) else {
            (self.on_stage)(&format!("{kind}: {}", self.clock.skipped()));
            return Ok(None);
        };
        if coarse {
            settings.max_iterations = settings.max_iterations.min(self.opts.coarse_max_iterations);
            settings.optimality_tol = settings.optimality_tol.max(self.opts.coarse_optimality_tol);
            settings.feasibility_tol = settings
                .feasibility_tol
                .max(self.opts.coarse_feasibility_tol);
        }
        // Values and first derivatives are checked before the solve. The
        // second derivatives of every row (all weights 1) cost several
        // times a solver's Hessian, which skips rows without a multiplier
        // (scenario 1's pipeline: 7 % of its time): they are checked when
        // the solver stops at its start on non-finite values, and then the
        // stage is built again from the full check (bent if needed) and
        // solved again.
        let mut full_check = false;
        let (nlp, n_c, mut out, pairs) = loop {
            let (nlp, pairs) = self.build_finite(&describe, full_check)?;
            if !full_check {
                (self.on_stage)(&format!(
                    "{describe}: {} variables, {} constraints ({} pairwise)",
                    nlp.num_vars(),
                    nlp.num_cons(),
                    pairs.len()
                ));
            }
            let n_c = self.p4.discretization.collocation_intervals;
            let warm = match (&self.last, self.opts.init.as_ref()) {
                (Some((prev, out, n_prev)), _) if warm => {
                    Some(carry_multipliers(prev, out, *n_prev, &nlp, n_c))
                }
                (
                    None,
                    Some(Init {
                        multipliers: Some(m),
                        ..
                    }),
                ) => Some(carry_named(
                    m.rows.iter().map(|(n, l)| (n.as_str(), *l)),
                    m.collocation_intervals,
                    &nlp,
                    n_c,
                    vec![0.0; nlp.num_vars()],
                )),
                _ => None,
            };
            settings.warm_start = warm.is_some();
            let out = self.solver.solve(&nlp, &settings, warm.as_ref())?;
            if !full_check
                && out.status == Status::EvaluationError
                && out.iterations == 0
                && !nlp.non_finite_terms(nlp.initial_point()).is_empty()
            {
                full_check = true;
                continue;
            }
            break (nlp, n_c, out, pairs);
        };
        self.clock.record(&out);
        if out.status == Status::EvaluationError && out.x.len() == nlp.num_vars() {
            let bad = nlp.non_finite_terms(&out.x);
            let traj = self.p4.decode(&out.x);
            out.message += &format!("; {}", describe_non_finite(&bad, &self.p4, &traj));
        }
        let mut report = stage_report(kind, n_c, self.added, &nlp, &out);
        report.warm_start_only = coarse;
        self.stages.push(report);
        self.last_start = self.traj.clone();
        self.misses.clear();
        if out.x.iter().all(|v| v.is_finite()) {
            self.traj = self.p4.decode(&out.x);
            // pairwise rows whose later vehicle left its window as the
            // durations moved
            self.misses = self
                .p4
                .window_misses_of(&pairs, &self.last_start, &self.traj);
            if !self.misses.is_empty() {
                (self.on_stage)(&window_note(&self.misses));
            }
        }
        self.last = Some((nlp, out, n_c));
        Ok(Some(()))
    }

    /// Build the NLP around the current trajectories, making sure that
    /// every term is finite with finite first derivatives (and second ones,
    /// with `second`) at the start: if not, the start is bent
    /// deterministically (up to three times, further each time) and the
    /// offending terms are named if that does not help. Returns the NLP
    /// and its pairwise rows.
    fn build_finite(
        &mut self,
        describe: &str,
        second: bool,
    ) -> Result<(Problem, Vec<PairPoint>), CtpError> {
        let mut reverted = false;
        loop {
            for attempt in 0..=3 {
                let pairs = self.p4.pair_rows(&self.traj, self.p4.separation_margin);
                let nlp = self.p4.build_with_pairs(&self.traj, &pairs)?;
                let bad = if second {
                    nlp.non_finite_terms(nlp.initial_point())
                } else {
                    nlp.non_finite_first_order(nlp.initial_point())
                };
                if bad.is_empty() {
                    return Ok((nlp, pairs));
                }
                let what = describe_non_finite(&bad, &self.p4, &self.traj);
                if attempt == 3 {
                    // the last stage's result cannot start this one: its
                    // own start (which was finite) can, once
                    if !reverted && !self.stages.is_empty() {
                        (self.on_stage)(&format!(
                            "{describe}: the last solve's point is not finite here ({what}); starting from that solve's start instead"
                        ));
                        self.traj = self.last_start.clone();
                        reverted = true;
                        break;
                    }
                    return Err(CtpError::NonFinite(format!(
                        "{describe}: non-finite values or derivatives at the start, also after 3 deterministic perturbations: {what}"
                    )));
                }
                (self.on_stage)(&format!(
                    "{describe}: start not finite ({what}); bending the start (attempt {})",
                    attempt + 1
                ));
                self.traj = bend(&self.p4, &self.traj, (attempt + 1) as f64);
            }
        }
    }

    /// Phase 1: the grids of the multiresolution strategy, coarse to fine,
    /// each warm-started from the last solution and its multipliers
    /// ([`carry_multipliers`]).
    fn multiresolution(&mut self) -> Result<(), CtpError> {
        let grids = grids(&self.p4, self.opts.multiresolution);
        let last = grids.len() - 1;
        for (i, n_c) in grids.into_iter().enumerate() {
            self.p4.set_collocation(n_c);
            let mut describe = format!("grid N_c = {n_c}");
            if i == last && self.opts.refine {
                if let Some(m) = self.opts.init.as_ref().and_then(|i| i.multipliers.as_ref()) {
                    // the refinement points of the warm start's solve
                    let (new, new_pairs) = self.add_named_points(m);
                    self.added += new + new_pairs;
                    describe += &format!(" (+{new} path, +{new_pairs} pairwise points carried)");
                }
            }
            if i == last && (i > 0 || self.opts.init.is_some()) && self.opts.refine {
                // predict the refinement points of the final grid from the
                // coarse solution: the rows it would need between the
                // final grid's points go in before the final solve
                let (new, new_pairs) = self.add_refinement_points();
                self.added += new + new_pairs;
                describe += &format!(" (+{new} path, +{new_pairs} pairwise points predicted)");
            }
            // every grid after the first starts from the last one's
            // multipliers, carried onto the new grid
            if self
                .stage("grid", describe.clone(), i > 0, i < last)?
                .is_none()
            {
                break;
            }
            // a coarse grid whose pairwise rows read the later aircraft
            // outside their windows (the durations moved far from the
            // start's) where the pair is within reach is solved again with
            // the windows at its solution's durations, so that the next
            // grid starts from the right separations (the final grid's
            // windows are the refinement's)
            let mut again = 0;
            while i < last
                && again < WINDOW_RESOLVES
                && stopped_infeasible(&self.stages).is_none()
                && self.windows_left_within_reach()
            {
                again += 1;
                let d = format!("{describe} (pairwise windows re-placed)");
                if self.stage("grid", d, true, true)?.is_none() {
                    return Ok(());
                }
            }
            if stopped_infeasible(&self.stages).is_some() {
                (self.on_stage)("stopping: the stage is locally infeasible");
                break;
            }
        }
        Ok(())
    }

    /// Whether the last solve read a pair within reach (the term's reach
    /// plus half the screening margin, as for rows coming within reach)
    /// outside its window.
    fn windows_left_within_reach(&self) -> bool {
        let half = self.p4.separation_margin / 2.0;
        self.misses.iter().any(|m| {
            let term = &*self.p4.terms.pair[m.point.term];
            m.distance_m < ctp_model::declare::DynPairTerm::reach(term) + half
        })
    }

    /// Add the refinement points that the rows of `m` name (`[tau=x]`, of
    /// a path term of a vehicle or of a pairwise term); returns (path,
    /// pairwise) points new to the problem.
    fn add_named_points(&mut self, m: &Multipliers) -> (usize, usize) {
        let (points, pairs) = named_points(&self.p4, m);
        let new = points
            .iter()
            .enumerate()
            .map(|(j, pts)| self.p4.add_points(j, pts))
            .sum();
        (new, self.p4.add_pair_points(&pairs))
    }

    /// The tolerance of the refinement's samples
    /// ([`SolveOptions::refine_tolerance`]).
    fn refine_tol(&self) -> f64 {
        self.opts
            .refine_tolerance
            .unwrap_or(self.opts.settings.feasibility_tol.max(1e-6))
    }

    /// Add the refinement points of the current trajectories on the fine
    /// grids of the current collocation grid; returns (path, pairwise).
    fn add_refinement_points(&mut self) -> (usize, usize) {
        let fine = 20 * self.p4.discretization.collocation_intervals;
        let tol = self.refine_tol();
        let ms = &self.p4.mission;
        let dip_tol = dip_tolerance(ms, tol);
        let points = refinement_points(ms, &self.p4.terms, &self.traj, fine, tol, dip_tol);
        let pairs = pair_refinement_points(ms, &self.p4.terms, &self.traj, fine, tol, dip_tol);
        let new = points
            .iter()
            .enumerate()
            .map(|(j, pts)| self.p4.add_points(j, pts))
            .sum();
        (new, self.p4.add_pair_points(&pairs))
    }

    /// Phase 2: after the last grid, add rows where the fine grids are
    /// violated — path terms on the 20x grid in tau, pairwise terms on the
    /// fine common-time grid, each violated run's worst point — and
    /// pairwise rows that came within reach, and re-solve warm-started with
    /// the multipliers carried, until nothing is added.
    fn refine(&mut self) -> Result<(), CtpError> {
        let fine = 20 * self.p4.discretization.collocation_intervals;
        let tol = self.refine_tol();
        let mut pending = false;
        for _ in 0..self.opts.max_refine_rounds {
            let (new, new_pairs) = if self.opts.refine {
                self.add_refinement_points()
            } else {
                (0, 0)
            };
            let margin = self.p4.separation_margin;
            let had = self.p4.pair_rows(&self.last_start, margin);
            let near = self.p4.pair_rows(&self.traj, margin / 2.0);
            let had_obst = self.p4.screened_rows(&self.last_start, margin);
            let near_obst = self.p4.screened_rows(&self.traj, margin / 2.0);
            let reach_new = near.iter().filter(|r| !had.contains(r)).count()
                + near_obst
                    .iter()
                    .filter(|r| had_obst.binary_search(r).is_err())
                    .count();
            // the pairwise rows whose later vehicle left its window as the
            // durations moved in the last solve: the rebuild places their
            // windows at the new durations
            let moved = self.misses.len();
            pending = new + new_pairs + reach_new + moved > 0;
            if !pending {
                break;
            }
            self.added += new + new_pairs;
            let describe = format!(
                "refine: +{new} path points, +{new_pairs} pairwise points ({} in all), +{reach_new} screened rows in reach, {moved} pairwise windows re-placed",
                self.added
            );
            if self.stage("refine", describe, true, false)?.is_none()
                || stopped_infeasible(&self.stages).is_some()
            {
                return Ok(());
            }
        }
        // the round limit was reached with rows still to add
        self.exhausted = pending && self.opts.refine && self.still_violated(fine, tol);
        Ok(())
    }

    fn still_violated(&self, fine: usize, tol: f64) -> bool {
        let ms = &self.p4.mission;
        let dip_tol = dip_tolerance(ms, tol);
        refinement_points(ms, &self.p4.terms, &self.traj, fine, tol, dip_tol)
            .iter()
            .any(|p| !p.is_empty())
            || !pair_refinement_points(ms, &self.p4.terms, &self.traj, fine, tol, dip_tol)
                .is_empty()
    }

    /// Phase 3: the independent check of the final trajectories, and the
    /// report.
    fn report(self) -> Result<SolveReport, CtpError> {
        let solve_time_s = self.clock.elapsed();
        let mission = self.p4.mission.clone();
        let mut copt = CheckOptions::for_mission(&mission);
        copt.collocation_intervals = self.p4.discretization.collocation_intervals;
        let check = check_terms(&mission, &self.p4.terms, &self.traj, &copt);
        let (nlp, out, n_c) = self.last.ok_or_else(|| {
            CtpError::Usage("the time limit left no time for a first solve".into())
        })?;
        let multipliers = Multipliers::of(&nlp, &out, n_c);
        let time_limited = self.clock.limited;
        let window_misses = self.misses.len();
        Ok(SolveReport {
            mission,
            solver: self.opts.solver.clone(),
            status: run_status(&self.stages, self.clock.limit_status()),
            budget_limited: self.clock.budget_spent,
            stages: self.stages,
            trajectories: self.traj,
            check,
            refinement_points: self.added,
            refinement_exhausted: self.exhausted,
            window_misses,
            time_limited,
            solve_time_s,
            sizes: [
                nlp.num_vars(),
                nlp.num_cons(),
                nlp.jacobian_structure().nnz(),
                nlp.hessian_structure().nnz(),
            ],
            formulation: Formulation::Flat,
            terms: self.p4.terms.names(),
            scenario_hash: self.scenario_hash,
            collocation: None,
            multipliers,
            refinement: crate::kkt::Refinement::of(&self.p4),
        })
    }
}

/// Re-solves of a coarse grid whose pairwise windows its solution left.
const WINDOW_RESOLVES: usize = 2;

/// The pairwise rows a solve evaluated outside their window, for the
/// stage log: how many, and the worst position and distance errors.
fn window_note(misses: &[ctp_model::problems::WindowMiss]) -> String {
    let (mut spans, mut pos, mut dist) = (0, 0.0f64, 0.0f64);
    for m in misses {
        spans = spans.max(m.spans);
        pos = pos.max(m.position_error_m);
        dist = dist.max(m.distance_error_m.abs());
    }
    format!(
        "window: {} pairwise rows evaluated outside their window (up to {spans} spans, position error up to {pos:.3} m, distance error up to {dist:.3} m)",
        misses.len()
    )
}

/// The terms of `bad` with vehicle and true time, for messages:
/// `UCAV1.envelope[17] (first derivative; UCAV1 at t = 20.4 s)`.
pub fn describe_non_finite(bad: &[(String, &str)], p4: &Problem4, traj: &[Trajectory]) -> String {
    let n_c = p4.discretization.collocation_intervals as f64;
    let mut parts: Vec<String> = bad
        .iter()
        .take(6)
        .map(|(label, what)| {
            let veh = p4
                .mission
                .vehicles
                .iter()
                .position(|v| label.starts_with(&format!("{}.", v.name)));
            let tau = label.rsplit_once('[').and_then(|(_, t)| {
                let t = t.trim_end_matches(']');
                match t.strip_prefix("tau=") {
                    Some(x) => x.parse::<f64>().ok(),
                    None => t.parse::<f64>().ok().map(|n| n / n_c),
                }
            });
            let when = match (veh, tau) {
                (Some(j), Some(tau)) => format!(
                    "; {} at t = {:.1} s",
                    p4.mission.vehicles[j].name,
                    tau * traj[j].duration
                ),
                (Some(j), None) => format!("; {}", p4.mission.vehicles[j].name),
                _ => String::new(),
            };
            format!("{label} ({what}{when})")
        })
        .collect();
    if bad.len() > 6 {
        parts.push(format!("and {} more", bad.len() - 6));
    }
    parts.join(", ")
}

/// The trajectories bent sideways: interior control points moved
/// horizontally, perpendicular to the line IP -> AAR centre, by
/// `0.5 % x amount` of its length times `sin(pi i / (m - 1))`, and up by
/// `10 m x amount` the same way. Deterministic: a start that puts a term on
/// a singular point (a norm at zero, an angle on its branch cut) leaves it.
pub fn bend(p4: &Problem4, traj: &[Trajectory], amount: f64) -> Vec<Trajectory> {
    traj.iter()
        .zip(&p4.mission.vehicles)
        .enumerate()
        .map(|(j, (t, v))| {
            let d = [v.aar_center[0] - v.ip[0], v.aar_center[1] - v.ip[1]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1.0);
            let side = [-d[1] / len, d[0] / len];
            // alternate sides per vehicle so that two crossing lines part
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            let m = t.spline.control_points.len();
            let mut t = t.clone();
            for (i, p) in t.spline.control_points.iter_mut().enumerate() {
                if i < 2 || i + 2 >= m {
                    continue; // keep the boundary conditions' points
                }
                let w = (std::f64::consts::PI * i as f64 / (m - 1) as f64).sin();
                p[0] += sign * 0.005 * amount * len * w * side[0];
                p[1] += sign * 0.005 * amount * len * w * side[1];
                p[2] += 10.0 * amount * w;
            }
            t
        })
        .collect()
}

/// The start of a warm run: `init` in the mission's vehicle order, each
/// with the problem's number of control points on its own knots (the
/// solve is then on those knots, [`Problem4::set_knots_of`]: a re-plan's
/// exact remainder, [`crate::replan`]); a spline with another count is
/// re-fitted onto the uniform knots by least squares to 8 m samples of its
/// positions.
fn start_of(p4: &Problem4, init: &[Trajectory]) -> Result<Vec<Trajectory>, CtpError> {
    let m = p4.num_control_points();
    p4.mission
        .vehicles
        .iter()
        .map(|v| {
            let t = init.iter().find(|t| t.name == v.name).ok_or_else(|| {
                CtpError::Usage(format!(
                    "the warm start has no trajectory of vehicle {}",
                    v.name
                ))
            })?;
            if !(t.duration.is_finite() && t.duration > 0.0) {
                return Err(CtpError::Usage(format!(
                    "the warm start's duration of {} is {} s: it must be positive and finite",
                    v.name, t.duration
                )));
            }
            if t.spline.control_points.len() == m {
                return Ok(t.clone());
            }
            let n = 8 * m;
            let taus: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
            let pts: Vec<[f64; 3]> = taus.iter().map(|&u| t.spline.eval(u).p).collect();
            Ok(Trajectory {
                name: t.name.clone(),
                duration: t.duration,
                spline: ctp_model::bspline::Spline::fit(&taus, &pts, m),
            })
        })
        .collect()
}

/// Run the whole pipeline. `on_stage` is called before each solve with a
/// one-line description (for progress output).
pub fn solve_with(
    scenario: &Scenario,
    opts: &SolveOptions,
    on_stage: &mut dyn FnMut(&str),
) -> Result<SolveReport, CtpError> {
    let solver = opts.registry.get(&opts.solver)?;
    solver.check_settings(&opts.settings)?;
    if opts.formulation == Formulation::Collocation {
        if opts.init.is_some() {
            return Err(CtpError::Usage(
                "a warm start (init) is taken by the flat formulation only".into(),
            ));
        }
        return solve_collocation(scenario, opts, solver, on_stage);
    }
    let mut p4 = problem4(scenario, opts)?;
    static_checks(&p4.mission, &p4.terms)?;
    let traj = match &opts.init {
        Some(init) => {
            let traj = start_of(&p4, &init.trajectories)?;
            p4.set_knots_of(&traj)?;
            traj
        }
        None => p4.initial_guess(),
    };
    let mut run = FlatRun::new(opts, solver, p4, traj, on_stage, scenario);
    run.multiresolution()?;
    if !run.clock.limited && stopped_infeasible(&run.stages).is_none() {
        run.refine()?;
    }
    run.report()
}

/// The collocation branch of [`solve_with`] (Problem 2 transcribed
/// directly, with the same declared terms): the same grids coarse to fine,
/// each warm-started from the last solution linearly interpolated onto the
/// new nodes; no fine-grid refinement (the rows hold at the nodes, and
/// between nodes the trajectory is whatever spline is fitted to them: the
/// check judges that spline). Then the B-spline fit with the scenario's
/// control points and the same independent check.
fn solve_collocation(
    scenario: &Scenario,
    opts: &SolveOptions,
    solver: std::sync::Arc<dyn Solver>,
    on_stage: &mut dyn FnMut(&str),
) -> Result<SolveReport, CtpError> {
    let p4 = problem4(scenario, opts)?;
    static_checks(&p4.mission, &p4.terms)?;
    let grids = grids(&p4, opts.multiresolution);
    let mission = p4.mission.clone();
    let user = user_terms(scenario, &mission, opts)?;
    let mut cp = Problem1::new(mission.clone())
        .to_virtual_time()
        .to_collocation(grids[0])?;
    cp.add_terms(user);
    let mut sol = cp.initial_guess();
    let mut stages = Vec::new();
    let mut clock = Clock::new(opts.time_limit_s);
    let mut last: Option<(Problem, Outcome)> = None;
    for &n_c in &grids {
        let Some(settings) = clock.stage_settings(&opts.settings) else {
            on_stage(&format!("collocation grid: {}", clock.skipped()));
            break;
        };
        cp.set_collocation(n_c)?;
        sol = sol.resample(n_c);
        let nlp = cp.build(&sol)?;
        on_stage(&format!(
            "collocation grid N_c = {n_c}: {} variables, {} constraints",
            nlp.num_vars(),
            nlp.num_cons()
        ));
        let out = solver.solve(&nlp, &settings, None)?;
        clock.record(&out);
        stages.push(stage_report("grid", n_c, 0, &nlp, &out));
        if out.x.iter().all(|v| v.is_finite()) {
            sol = cp.decode(&out.x);
        }
        last = Some((nlp, out));
        if stopped_infeasible(&stages).is_some() {
            on_stage("stopping: the stage is locally infeasible");
            break;
        }
    }
    let solve_time_s = clock.elapsed();
    let traj = cp.fit_trajectories(&sol, mission.discretization.control_points);
    let mut copt = CheckOptions::for_mission(&mission);
    copt.collocation_intervals = cp.n_c();
    let check = check_terms(&mission, &cp.terms, &traj, &copt);
    let (nlp, out) = last
        .ok_or_else(|| CtpError::Usage("the time limit left no time for a first solve".into()))?;
    let multipliers = Multipliers::of(&nlp, &out, cp.n_c());
    Ok(SolveReport {
        mission,
        solver: opts.solver.clone(),
        status: run_status(&stages, clock.limit_status()),
        budget_limited: clock.budget_spent,
        stages,
        trajectories: traj,
        check,
        refinement_points: 0,
        refinement_exhausted: false,
        window_misses: 0,
        time_limited: clock.limited,
        solve_time_s,
        sizes: [
            nlp.num_vars(),
            nlp.num_cons(),
            nlp.jacobian_structure().nnz(),
            nlp.hessian_structure().nnz(),
        ],
        formulation: Formulation::Collocation,
        terms: cp.terms.names(),
        scenario_hash: scenario.content_hash(),
        collocation: Some(sol),
        multipliers,
        refinement: crate::kkt::Refinement::default(),
    })
}

/// The NLP the single stage of a flat run on the final grid solves (a
/// run with `multiresolution` off: Problem 4 with the grid of `opts`
/// around the initial guess, bent like a solve's start where a term is not
/// finite there): what `ctp export` writes. The collocation transcription
/// is not exported.
pub fn final_grid_nlp(
    scenario: &Scenario,
    opts: &SolveOptions,
    on_stage: &mut dyn FnMut(&str),
) -> Result<(Problem4, Problem), CtpError> {
    if opts.formulation == Formulation::Collocation {
        return Err(CtpError::Usage(
            "the export writes the flat transcription (Problem 4); the collocation transcription is not exported".into(),
        ));
    }
    let solver = opts.registry.get(&opts.solver)?;
    let p4 = problem4(scenario, opts)?;
    let traj = p4.initial_guess();
    let mut run = FlatRun::new(opts, solver, p4, traj, on_stage, scenario);
    let n_c = run.p4.discretization.collocation_intervals;
    let (nlp, _) = run.build_finite(&format!("grid N_c = {n_c}"), false)?;
    Ok((run.p4, nlp))
}

/// [`solve_with`] without progress output.
pub fn solve(scenario: &Scenario, opts: &SolveOptions) -> Result<SolveReport, CtpError> {
    solve_with(scenario, opts, &mut |_| {})
}

#[cfg(test)]
mod tests {
    use super::{carry_on_grid, on_grid, run_status, StageReport, Status};

    fn stage(status: Status, coarse: bool) -> StageReport {
        StageReport {
            kind: "grid".into(),
            collocation_intervals: 25,
            extra_points: 0,
            variables: 1,
            constraints: 0,
            status,
            iterations: 1,
            objective: 0.0,
            max_violation: 0.0,
            solve_time_s: 0.0,
            eval_time_s: 0.0,
            evaluations: [0; 5],
            message: String::new(),
            history: Vec::new(),
            warm_start_only: coarse,
            counters: Default::default(),
        }
    }

    /// The run's status: the first deciding stage that did not converge;
    /// a run cut by a limit before its final grid says the limit, not a
    /// coarse grid's warm-start iteration budget.
    #[test]
    fn the_run_status_names_the_limit_that_cut_it() {
        let coarse_at_budget = [stage(Status::IterationLimit, true)];
        assert_eq!(
            run_status(&coarse_at_budget, Some(Status::TimeLimit)),
            Status::TimeLimit
        );
        assert_eq!(
            run_status(&coarse_at_budget, Some(Status::EvaluationLimit)),
            Status::EvaluationLimit
        );
        assert_eq!(run_status(&coarse_at_budget, None), Status::IterationLimit);
        let fine = [
            stage(Status::IterationLimit, true),
            stage(Status::Stalled, false),
        ];
        assert_eq!(run_status(&fine, Some(Status::TimeLimit)), Status::Stalled);
        let done = [stage(Status::Converged, false)];
        assert_eq!(
            run_status(&done, Some(Status::EvaluationLimit)),
            Status::EvaluationLimit
        );
        assert_eq!(run_status(&done, None), Status::Converged);
    }

    #[test]
    fn grid_rows_are_recognized_by_their_index() {
        assert_eq!(on_grid("UCAV2.n_h[17]"), Some(("UCAV2.n_h", 17)));
        assert_eq!(
            on_grid("separation[UCAV1,UCAV2][3]"),
            Some(("separation[UCAV1,UCAV2]", 3))
        );
        assert_eq!(on_grid("UCAV1.n_h[tau=0.176500]"), None);
        assert_eq!(on_grid("timing[UCAV1,UCAV2]"), None);
        assert_eq!(on_grid("UCAV1.initial.x"), None);
    }

    #[test]
    fn multipliers_are_interpolated_and_spread_over_the_finer_grid() {
        // 2 intervals -> 4: the shared points keep half their multiplier,
        // the new midpoints half the mean of their neighbours
        let v = [1.0, 3.0, 0.0];
        let got: Vec<f64> = (0..=4).map(|k| carry_on_grid(&v, k, 4)).collect();
        assert_eq!(got, vec![0.5, 1.0, 1.5, 0.75, 0.0]);
        // the same grid: unchanged
        assert_eq!(carry_on_grid(&v, 1, 2), 3.0);
        // 4 -> 2 (coarser): the shared points, twice the multiplier
        let w = [1.0, 0.0, 2.0, 0.0, 4.0];
        let got: Vec<f64> = (0..=2).map(|k| carry_on_grid(&w, k, 2)).collect();
        assert_eq!(got, vec![2.0, 4.0, 8.0]);
        // the total is kept, up to the end points, when the profile is smooth
        let v: Vec<f64> = (0..=25).map(|i| (i as f64 / 25.0).sin()).collect();
        let a: f64 = v.iter().sum::<f64>();
        let b: f64 = (0..=100).map(|k| carry_on_grid(&v, k, 100)).sum();
        assert!((a - b).abs() < 0.05 * a, "{a} {b}");
    }
}
