//! # ctp — cooperative trajectory planning for several UCAVs
//!
//! The library behind the `ctp` command. It re-exports the three crates of
//! the workspace and adds the solve pipeline of MODEL.md (multiresolution,
//! fine-grid refinement, verification) and file output.
//!
//! ```no_run
//! use ctp::pipeline::{solve, SolveOptions};
//! let scenario = ctp::model::scenario::Scenario::load("scenarios/scenario1.json").unwrap();
//! let report = solve(&scenario, &SolveOptions::default()).unwrap();
//! println!("J = {}", report.check.objective);
//! ```

pub use ctp_autodiff as autodiff;
pub use ctp_model as model;
pub use ctp_solvers as solvers;

pub mod bench;
pub mod compare;
pub mod error;
pub mod generate;
pub mod output;
pub mod pipeline;
pub mod plot;

pub use error::CtpError;
