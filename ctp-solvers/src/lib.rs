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
