//! # ctp-pipeline — the solve pipeline of ctp as a library
//!
//! Scenario -> Problem 4 (or the collocation transcription) ->
//! multiresolution solves -> fine-grid refinement -> independent check ->
//! solution file. The `ctp` command, the benches and the Python module all
//! call this crate; it depends on neither clap nor plotters.
//!
//! ```no_run
//! use ctp_pipeline::pipeline::{solve, SolveOptions};
//! let scenario = ctp_pipeline::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
//! let report = solve(&scenario, &SolveOptions::default()).unwrap();
//! println!("J = {}", report.check.objective);
//! ```

pub use ctp_autodiff as autodiff;
pub use ctp_model as model;
pub use ctp_solvers as solvers;

pub mod compare;
pub mod error;
pub mod export;
pub mod generate;
pub mod output;
pub mod pipeline;
pub mod quality;
pub mod replan;
pub mod single;
pub mod suite;

pub use error::CtpError;
