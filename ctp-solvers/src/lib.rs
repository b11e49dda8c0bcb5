//! # ctp-solvers
//!
//! Solver backends for the NLPs built by `ctp-model` (or any [`Nlp`]):
//!
//! * [`sqp`] — the built-in SQP (default): exact Hessian with inertia
//!   correction or damped BFGS, QP subproblems by a dense dual active-set
//!   method ([`dual_qp`], block by block on fleets: [`block_qp`]) with
//!   clarabel's elastic QP for inconsistent
//!   linearizations, filter line search with an exact-penalty fallback;
//!   for large problems sparse linear algebra ([`sparse`]: faer's sparse
//!   Cholesky) and a sparse interior-point QP ([`ipm_qp`]).
//! * `ipopt` — Ipopt 3.11 through FFI (cargo feature `ipopt`).
//! * [`alm`] — augmented Lagrangian outer loop over a bound-constrained
//!   inner solver.
//!
//! All share one [`Solver`] trait, one evaluation budget ([`EvalBudget`],
//! enforced for any backend by [`budget`]), one [`Settings`] type and one [`Outcome`]
//! type, and are selected by name with [`backend`].
//!
//! ## Which QP solver the SQP uses
//!
//! One table for every QP of the SQP (`n` variables); the measurement that
//! decided it, with the command that repeats it, is in docs/solvers.md
//! ("The QP solvers": every candidate timed on the QPs the SQP recorded on
//! the CI suite's cases, both scenarios and fleets of 4-32 aircraft).
//!
//! | QP | solver | measured (docs/solvers.md, "The QP solvers") |
//! |---|---|---|
//! | consistent, an active set to start from (the last QP's, or a warm start's multipliers), `n < 200` | [`dual_qp`] from that active set | 5-20x faster than [`ipm_qp`] and clarabel on every case, and exact |
//! | the same, `n >= 200` ([`block_qp::MIN_VARS`]) | [`block_qp`] (the dense method where the blocks do not split the QP) | 1.7x faster than [`dual_qp`] at 244 variables, 3.2x at 488, 12.6x at 976, 100x at 1952 (lanes); 1.5x slower on 8 crossing aircraft, whose blocks merge |
//! | consistent, no active set (the first QP of a cold start), `n < 1000` | [`dual_qp`] from the unconstrained minimum | the fastest up to 488 variables; at 976 clarabel and [`ipm_qp`] are 2.6-3.8x faster |
//! | the same, `n >= 1000` (option `cold_qp`) | [`ipm_qp`], its active set starting the next QPs | 10x faster than [`dual_qp`] at 1952 variables; clarabel is 1.9x faster still |
//! | sparse path (`n >= 4000`, option `linear_algebra`) | [`ipm_qp`]; [`dual_qp`] in the exact tail | no `n x n` matrix; no recorded case is this large |
//! | inconsistent linearization, or the plain QP's method failed | clarabel's elastic QP | the only one that solves it; the plain QP tried first costs a fifth to a third of it |

pub mod api;
pub mod block_qp;
pub mod budget;
pub mod dense;
pub mod dual_qp;
pub mod eval;
pub mod ipm_qp;
pub mod options;
pub mod registry;
pub mod sparse;
pub use api::*;
pub use ctp_autodiff::{Nlp, Sparsity};
pub use registry::Registry;

pub mod alm;
#[cfg(feature = "ipopt")]
pub mod ipopt;
pub mod sqp;
pub mod suite;
