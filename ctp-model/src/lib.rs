//! # ctp-model
//!
//! The cooperative trajectory planning model of `MODEL.md`: scenario files,
//! clamped cubic B-spline flat outputs, the corrected flatness map, the
//! paper's constraint and cost terms, and Problems 1-4 as types, ending in
//! the sparse NLP ([`ctp_autodiff::Problem`]) that every backend solves.
//!
//! The pipeline: [`Mission`] -> [`Problem1`] -> [`Problem2`] -> [`Problem3`]
//! -> [`Problem4`] -> [`ctp_autodiff::Problem`].

pub mod bspline;
pub mod builtin;
pub mod certify;
pub mod collocation;
pub mod declare;
pub mod expr;
pub mod flatness;
pub mod minima;
pub mod mission;
pub mod problems;
pub mod scaling;
pub mod scenario;
pub mod solution;
pub mod statics;
pub mod terms;
pub mod verify;

pub use mission::Mission;
pub use problems::{ModelError, PairPoint, Problem1, Problem2, Problem3, Problem4, Trajectory};
