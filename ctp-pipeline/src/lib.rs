//! # ctp-pipeline — the solve pipeline of ctp as a library
//!
//! Scenario -> Problem 4 (or the collocation transcription) ->
//! multiresolution solves -> fine-grid refinement -> independent check ->
//! solution file. The `ctp` command, the benches and the Python module all
//! call this crate; it depends on neither clap nor plotters.
//!
//! ## Solving a scenario
//!
//! [`pipeline::solve`] runs the whole pipeline with the options of `ctp
//! solve` ([`pipeline::SolveOptions`], the same defaults) and returns the
//! verified result:
//!
//! ```
//! use ctp_pipeline::model::scenario::Scenario;
//! use ctp_pipeline::pipeline::{solve, SolveOptions};
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/scenario1.json");
//! let scenario = Scenario::load(path).unwrap();
//! let report = solve(&scenario, &SolveOptions::default()).unwrap();
//! assert!(report.success(), "{}", report.verdict()); // converged, check holds
//! assert!(report.check.holds()); // the 20x fine grid and the forward integration
//! let file = ctp_pipeline::output::solution_file(&report); // what `ctp solve --out` writes
//! assert_eq!(file.vehicles.len(), 2);
//! ```
//!
//! ## Implementing a backend
//!
//! A backend implements [`solvers::Solver`]: it solves any [`autodiff::Nlp`]
//! from its initial point (and warm-start multipliers) and fills the shared
//! [`solvers::Outcome`]. Registered in [`pipeline::SolveOptions::registry`],
//! it runs through multiresolution, refinement and the check like the
//! built-in ones. This one runs the built-in SQP with the exact-penalty
//! line search and counts its solves in `Outcome.counters`:
//!
//! ```
//! use ctp_pipeline::autodiff::Nlp;
//! use ctp_pipeline::model::scenario::Scenario;
//! use ctp_pipeline::pipeline::{solve, SolveOptions};
//! use ctp_pipeline::solvers::{Outcome, Registry, Settings, Solver, SolverError, WarmStart};
//!
//! struct MeritSqp;
//!
//! impl Solver for MeritSqp {
//!     fn name(&self) -> &'static str {
//!         "sqp-merit"
//!     }
//!     fn solve(
//!         &self,
//!         nlp: &dyn Nlp,
//!         settings: &Settings,
//!         warm: Option<&WarmStart>,
//!     ) -> Result<Outcome, SolverError> {
//!         let sqp = Registry::builtin().get("sqp")?;
//!         let mine = settings.clone().with_option("line_search", "merit");
//!         let mut out = sqp.solve(nlp, &mine, warm)?;
//!         out.counters.insert("merit_solves".into(), 1);
//!         Ok(out)
//!     }
//! }
//!
//! let mut opts = SolveOptions { solver: "sqp-merit".into(), ..SolveOptions::default() };
//! opts.registry.register(Box::new(MeritSqp)).unwrap();
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/scenario1.json");
//! let report = solve(&Scenario::load(path).unwrap(), &opts).unwrap();
//! assert_eq!(report.solver, "sqp-merit");
//! assert!(report.check.holds());
//! ```
//!
//! A backend's own options are checked before anything is built by
//! [`solvers::Solver::check_settings`]; `ctp_solvers::suite` holds the
//! problem suite every backend is expected to pass.

pub use ctp_autodiff as autodiff;
pub use ctp_model as model;
pub use ctp_solvers as solvers;

pub mod compare;
pub mod error;
pub mod export;
pub mod generate;
pub mod kkt;
pub mod output;
pub mod pipeline;
pub mod quality;
pub mod replan;
pub mod replan_cost;
pub mod replan_release;
pub mod replan_start;
pub mod simulate;
pub mod single;
pub mod suite;

pub use error::CtpError;
