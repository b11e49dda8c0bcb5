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
//!   Cholesky) and clarabel on the plain QP; a sparse interior-point QP
//!   ([`ipm_qp`]) for the dense path's cold first QP.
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
//! One table for every QP of the SQP (`n` variables); the measurements that
//! decided it, with the commands that repeat them, are in docs/solvers.md
//! ("The QP solvers": every candidate timed on the QPs the SQP recorded on
//! the CI suite's cases, both scenarios and fleets of 4-32 aircraft, and 64
//! on the sparse path; "Cold QP": whole solves).
//!
//! | QP | solver | measured (docs/solvers.md) |
//! |---|---|---|
//! | consistent, an active set to start from (the last QP's, or a warm start's multipliers), `n < 200` | [`dual_qp`] from that active set | 6-25x faster than [`ipm_qp`] and clarabel on every case, and exact |
//! | the same, `n >= 200` ([`block_qp::MIN_VARS`]) | [`block_qp`] (the dense method where the blocks do not split the QP) | 1.3x faster than [`dual_qp`] at 244 variables, 3.5x at 488, 8.2x at 976, 58x at 1952 (lanes); 1.4x slower in all on 8 crossing aircraft, whose blocks merge (the fastest on 80 of its 136 warm QPs) |
//! | consistent, no active set (the first QP of a cold start), `n < 1000` (option `cold_qp_min_vars`) | [`dual_qp`] from the unconstrained minimum | the fastest QP up to 488 variables; at 976 (16 aircraft) the interior-point methods solve the QP 2.0-2.7x faster than the dense method (by blocks it is 1.9 s against 2.3 s and 1.7 s), but the whole solve from their start took 102 (ipm) and 156 iterations (clarabel, a local optimum 1.6 % worse) against 98 |
//! | the same, `n >= 1000` (option `cold_qp`) | [`ipm_qp`], its active set starting the next QPs | 11x faster than [`dual_qp`] at 1952 variables (by blocks the same QP took 0.15 s against 0.51 s, and the whole solve from the dual start 103 iterations against 112, one case); clarabel solves the QP 2.1x faster, but the whole solves from the two starts differ by 3 % and 19 %, one case each way (24 aircraft: 147 iterations, 74.1 s against clarabel's 155, 76.7 s; 32: 112, 75.5 s against 90, 60.9 s; the same J) |
//! | sparse path (`n >= 4000`, option `linear_algebra`) | clarabel on the plain QP, on the sparse model and Jacobian (option `sparse_qp`; `ipm`: [`ipm_qp`]); [`dual_qp`] in the exact tail | no `n x n` matrix; on 64 aircraft at m = 21 (4096 variables) [`ipm_qp`] took 8x the time of clarabel on the recorded plain QPs, 3x on those that ended in the elastic QP, and the whole solve's first grid made its 100 iterations in 111 s against 598 s by [`ipm_qp`] (the same load; 19 of 166 plain QPs failed against 47 of 143, 27 elastic QPs against 91) |
//! | inconsistent linearization, or the plain QP's method failed | clarabel's elastic QP | the only one that solves it; the plain QP tried first costs about two thirds of it on 8 crossing aircraft, about as much as the elastic QP on 16 crossing aircraft (24 s and 32 s: the Hessian is one dense block) |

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
