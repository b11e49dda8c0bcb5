//! # ctp-autodiff
//!
//! Exact sparse first and second derivatives for nonlinear programs whose
//! objective and constraints are sums of small *terms*.
//!
//! A term is written **once**, as a Rust function generic over the scalar type
//! (any [`Scalar`], i.e. `f64` or a `num-dual` dual number), and declares at
//! build time which decision variables it reads. From it the framework derives
//!
//! * the values (with `f64`),
//! * the dense Jacobian block of the term's rows with respect to its own
//!   variables (forward mode with [`num_dual::DualSVec64`]),
//! * the dense Hessian of the weighted sum of its rows (forward-over-forward
//!   with [`num_dual::Dual2SVec64`]) over its own variables only,
//!
//! and scatters these into sparsity patterns that are fixed once, when the
//! problem is built ([`ProblemBuilder::build`]). The result, [`Problem`],
//! implements the [`Nlp`] interface that every solver backend consumes.
//! No finite differences are used anywhere; the [`check`] module compares the
//! exact derivatives against central differences for tests.
//!
//! Evaluation allocates nothing: dual numbers of static size live on the stack
//! and the term writes its rows through an [`Out`] sink.
//!
//! The same terms are also *recorded*: [`trace::Traced`] is a [`Scalar`]
//! whose arithmetic goes to a tape, [`Problem::record`] turns a whole
//! problem into one expression graph, and [`nl::write_nl`] writes it as an
//! AMPL `.nl` file for solvers outside ctp ([`nl_read`] reads it back).

pub mod check;
pub mod nl;
pub mod nl_read;
mod nlp;
mod problem;
mod record;
mod select;
mod term;
pub mod trace;

pub use nlp::{Nlp, Sparsity};
pub use problem::{BuildError, Problem, ProblemBuilder, RowSpec, VarSpec};
pub use record::{RecordError, Recorded};
pub use select::Select;
pub use term::{
    dual_hessian, dual_hessian_u, second_order, Composed, Kernel, LinearBlock, LinearTerm, Out,
    Scalar, SecondOrder, Term, TermBlock,
};

pub use num_dual;
