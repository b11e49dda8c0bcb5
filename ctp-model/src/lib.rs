//! # ctp-model
//!
//! The cooperative trajectory planning model of Gu, Zhang, Chen and Shen
//! (the project's `docs/model.md`): scenario files, clamped cubic B-spline
//! flat outputs, the corrected flatness map, the paper's constraint and
//! cost terms, and Problems 1-4 as types, ending in the sparse NLP
//! ([`ctp_autodiff::Problem`]) that every backend solves.
//!
//! The pipeline: [`Mission`] -> [`Problem1`] -> [`Problem2`] -> [`Problem3`]
//! -> [`Problem4`] -> [`ctp_autodiff::Problem`].
//!
//! ## Declaring a term
//!
//! A term is one declaration ([`declare`]) against one aircraft's state in
//! SI units; the NLP's rows, their exact derivatives, the fine-grid check
//! and refinement all come from it. A 6000 m ceiling, added to scenario 1's
//! NLP and checked on the straight-line start:
//!
//! ```
//! use ctp_autodiff::{Nlp, Out, Scalar};
//! use ctp_model::declare::{vehicle_term, Kind, Position, Row, TermSet, VehicleAt, VehicleTerm};
//! use ctp_model::scenario::Scenario;
//! use ctp_model::verify::{check_terms, CheckOptions};
//! use ctp_model::{Mission, Problem4};
//!
//! struct Ceiling;
//!
//! impl VehicleTerm for Ceiling {
//!     type Inputs = Position; // reads the position only
//!     fn name(&self) -> &str {
//!         "ceiling"
//!     }
//!     fn kind(&self) -> Kind {
//!         Kind::Path
//!     }
//!     fn rows(&self, _j: usize) -> Vec<Row> {
//!         vec![Row::at_most("ceiling", 6000.0).scale(1000.0).unit("m")]
//!     }
//!     fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
//!         out.set(0, s.pos[2]);
//!     }
//! }
//!
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/scenario1.json");
//! let mission = Mission::from_scenario(&Scenario::load(path).unwrap());
//! let mut p4 = Problem4::new(mission.clone(), mission.discretization.clone()).unwrap();
//! p4.add_terms(TermSet { vehicle: vec![vehicle_term(Ceiling)], ..TermSet::default() })
//!     .unwrap();
//! let start = p4.initial_guess();
//! let nlp = p4.build(&start).unwrap();
//! // one row per aircraft and collocation point, named after the term
//! let rows = (0..nlp.num_cons()).filter(|&i| nlp.con_name(i).contains(".ceiling[")).count();
//! assert_eq!(rows, 2 * (mission.discretization.collocation_intervals + 1));
//! // the check evaluates it on the 20x fine grid, like the built-in terms
//! let report = check_terms(&mission, &p4.terms, &start, &CheckOptions::for_mission(&mission));
//! assert!(report.terms.iter().any(|t| t == "ceiling"));
//! ```
//!
//! Path, terminal, cost, pairwise and mission-wide terms, and what the
//! framework derives from them, are described in the project's
//! `docs/terms.md`.

pub mod approach;
pub mod bspline;
pub mod builtin;
pub mod certify;
pub mod collocation;
pub mod declare;
pub mod expr;
pub mod flatness;
pub mod geometry;
pub mod impossible;
pub mod minima;
pub mod mission;
pub mod problems;
pub mod scaling;
pub mod scenario;
pub mod solution;
pub mod statics;
pub mod sweep;
pub mod terms;
pub mod termspec;
pub mod trajectory;
pub mod validate;
pub mod verify;

pub use mission::Mission;
pub use problems::{ModelError, PairPoint, Problem1, Problem2, Problem3, Problem4, Trajectory};
