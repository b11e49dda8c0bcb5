//! The single-NLP mode of `ctp compare` and suites: every backend solves
//! exactly the same NLP — Problem 4 on the final grid (the scenario's N_c or
//! the override), built around the first guess of MODEL.md (the straight
//! line), with the pairwise rows screened at that start — with no coarse
//! grids and no refinement. The NLP's own verdict (status, objective,
//! largest row violation, KKT residual) is what the backends are compared
//! on; the mission check of the decoded trajectories (20x fine grid) is
//! reported apart: a converged NLP without refinement can still violate the
//! fine grid between its collocation points.
//!
//! [`nlp_fingerprint`] hashes the NLP (sizes, names, bounds, start, sparsity)
//! so a report shows that every backend was given the same problem.

use crate::pipeline::{problem4, Formulation, SolveOptions};
use crate::CtpError;
use ctp_autodiff::{Nlp, Problem};
use ctp_model::scenario::Scenario;
use ctp_model::verify::{check_terms, CheckOptions, CheckReport};
use ctp_model::Problem4;
use ctp_model::Trajectory;
use ctp_solvers::Status;
use serde::{Deserialize, Serialize};

/// The NLP's own verdict of one solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NlpVerdict {
    /// [`nlp_fingerprint`] of the NLP solved.
    pub fingerprint: String,
    /// The backend's status.
    pub status: Status,
    /// The NLP's objective at the final point.
    pub objective: f64,
    /// Largest row or bound violation of the NLP at the final point.
    pub max_violation: f64,
    /// Infinity norm of the gradient of the Lagrangian at the final point
    /// (as the backend reports it).
    pub kkt_residual: f64,
    /// Iterations.
    pub iterations: usize,
}

/// A single-NLP solve.
#[derive(Clone, Debug)]
pub struct SingleReport {
    /// Backend.
    pub solver: String,
    /// The NLP's verdict.
    pub nlp: NlpVerdict,
    /// The mission check of the decoded trajectories (reported apart).
    pub check: CheckReport,
    /// Final trajectories.
    pub trajectories: Vec<Trajectory>,
    /// Evaluations (objective, gradient, constraints, Jacobian, Hessian).
    pub evaluations: [usize; 5],
    /// Wall time of the backend call, s.
    pub solve_time_s: f64,
    /// Variables, rows, Jacobian and Hessian nonzeros.
    pub sizes: [usize; 4],
}

impl SingleReport {
    /// The NLP converged (the mode's notion of solved before the quality
    /// rule).
    pub fn converged(&self) -> bool {
        self.nlp.status == Status::Converged
    }
}

/// SHA-256 fingerprint of everything that defines the NLP: sizes, variable and row
/// names and bounds, the starting point (bits) and the sparsity patterns.
pub fn nlp_fingerprint(nlp: &Problem) -> String {
    let mut bytes: Vec<u8> = Vec::new();
    let mut put = |v: f64| bytes.extend_from_slice(&v.to_bits().to_le_bytes());
    for v in nlp.var_specs() {
        put(v.lo);
        put(v.hi);
    }
    for r in nlp.row_specs() {
        put(r.lo);
        put(r.hi);
    }
    for &x in nlp.initial_point() {
        put(x);
    }
    for v in nlp.var_specs() {
        bytes.extend_from_slice(v.name.as_bytes());
        bytes.push(0);
    }
    for r in nlp.row_specs() {
        bytes.extend_from_slice(r.name.as_bytes());
        bytes.push(0);
    }
    let j = nlp.jacobian_structure();
    let h = nlp.hessian_structure();
    for s in [j, h] {
        for k in s.rows.iter().chain(&s.cols) {
            bytes.extend_from_slice(&(*k as u64).to_le_bytes());
        }
        bytes.push(0);
    }
    ctp_model::scenario::fingerprint(&bytes)
}

/// The NLP of the single-NLP mode for `scenario` with `opts`' overrides
/// and terms, and its Problem 4.
pub fn single_nlp(
    scenario: &Scenario,
    opts: &SolveOptions,
) -> Result<(Problem4, Problem), CtpError> {
    if opts.formulation != Formulation::Flat {
        return Err(CtpError::Usage(
            "the single-NLP mode solves the flat formulation (Problem 4); the collocation transcription runs in the pipeline mode".into(),
        ));
    }
    let p4 = problem4(scenario, opts)?;
    let nlp = p4.build(&p4.initial_guess())?;
    Ok((p4, nlp))
}

/// Solve the single NLP of `scenario` with `opts.solver` (looked up in
/// `opts.registry`) under `opts.settings` (its time limit cut to
/// `opts.time_limit_s`), then check the decoded trajectories.
pub fn solve_single(scenario: &Scenario, opts: &SolveOptions) -> Result<SingleReport, CtpError> {
    let solver = opts.registry.get(&opts.solver)?;
    solver.check_settings(&opts.settings)?;
    let (p4, nlp) = single_nlp(scenario, opts)?;
    let mut settings = opts.settings.clone();
    settings.time_limit_s = settings.time_limit_s.min(opts.time_limit_s);
    settings.warm_start = false;
    let out = solver.solve(&nlp, &settings, None)?;
    let trajectories = if out.x.len() == nlp.num_vars() && out.x.iter().all(|v| v.is_finite()) {
        p4.decode(&out.x)
    } else {
        p4.initial_guess()
    };
    let mut copt = CheckOptions::for_mission(&p4.mission);
    copt.collocation_intervals = p4.discretization.collocation_intervals;
    let check = check_terms(&p4.mission, &p4.terms, &trajectories, &copt);
    let s = &out.stats;
    Ok(SingleReport {
        solver: opts.solver.clone(),
        nlp: NlpVerdict {
            fingerprint: nlp_fingerprint(&nlp),
            status: out.status,
            objective: out.objective,
            max_violation: out.max_violation,
            kkt_residual: out.kkt_residual,
            iterations: out.iterations,
        },
        check,
        trajectories,
        evaluations: [
            s.objective,
            s.gradient,
            s.constraints,
            s.jacobian,
            s.hessian,
        ],
        solve_time_s: s.total_time_s,
        sizes: [
            nlp.num_vars(),
            nlp.num_cons(),
            nlp.jacobian_structure().nnz(),
            nlp.hessian_structure().nnz(),
        ],
    })
}
