//! The SQP's options (`Settings::options`, table [`crate::options::SQP`])
//! and its tuning constants.

use crate::api::{Settings, SolverError};

/// Backend-specific options.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Options {
    /// Which method solves the plain QP (option `qp`; [`QpChoice`]).
    pub(super) qp: QpChoice,
    /// The dual QP block by block ([`crate::block_qp`]).
    pub(super) qp_blocks: bool,
    /// Dense path, `qp = auto`, from `cold_qp_min_vars` variables on: the
    /// solver of a QP without an active set to start from (option
    /// `cold_qp`).
    pub(super) cold_qp: ColdQp,
    /// Sparse path, `qp = auto`: the solver of the plain QP outside the
    /// exact tail (option `sparse_qp`).
    pub(super) sparse_qp: SparseQp,
    /// Variables from which `cold_qp` takes the cold QP (option
    /// `cold_qp_min_vars`).
    pub(super) cold_qp_min_vars: usize,
    pub(super) screening: bool,
    pub(super) soc: bool,
    /// Dense path: eigenvalue modification of an indefinite Hessian (else
    /// the `rho J_A'J_A` convexification and the diagonal shift).
    pub(super) eigen: bool,
    /// Dense path, near feasibility (`convexify_max_viol`): the
    /// eigenvalue modification that keeps the exact reduced Hessian on
    /// the active rows' null space ([`crate::dense::modify_reduced`],
    /// `hessian_modification = reduced`) in place of `rho J_A'J_A`.
    pub(super) reduced: bool,
    pub(super) convexify: bool,
    /// Dense path: up to this l1 violation an indefinite exact Hessian is
    /// first convexified by `rho J_A'J_A` on its failing blocks
    /// ([`crate::dense::convexify_blocks`], the rows active in the last
    /// QP); the eigenvalue modification takes the blocks where that fails
    /// and the iterates farther from feasibility, where the active set is
    /// still moving (option `convexify_max_viol`; docs/solvers.md,
    /// "Convexification near feasibility").
    pub(super) convexify_max_viol: f64,
    pub(super) filter: bool,
    pub(super) penalty_init: f64,
    pub(super) penalty_max: f64,
    /// Bound on `|d|_inf` (scaled variables: km, 100 s) of the elastic
    /// QP's step (option `elastic_step_bound`), on top of the line
    /// search's step bound: the elastic QP is the one of an inconsistent
    /// linearization (or of a plain QP the other methods could not solve),
    /// and its step is the least trustworthy (docs/solvers.md, "Bounded
    /// elastic steps").
    pub(super) elastic_radius: f64,
    /// Feasibility steps at stationary but infeasible iterates
    /// ([`SqpRun::feasibility_step`]).
    pub(super) feasibility_steps: bool,
    /// Linear algebra of the exact-Hessian model and its QP.
    pub(super) linalg: LinAlg,
    /// The elastic QP over the rows within reach of its step bound
    /// (option `elastic_reach_trim`).
    pub(super) reach_trim: bool,
    /// Screening radius of the first iteration (option
    /// `initial_screening_radius`, scaled units), before any step has set
    /// it to three times the last step. Row generation adds every omitted
    /// row the step violates, so the QP solved is the full one; the radius
    /// only decides how much the first QP starts with (docs/solvers.md,
    /// "Initial screening radius").
    pub(super) initial_radius: f64,
    /// Each dual active-set QP from the last one's active set (option
    /// `warm_active_set`).
    pub(super) warm_active_set: bool,
    /// The step box after a backtracking line search (option `step_box`).
    pub(super) step_box: bool,
}

/// The plain QP's method (option `qp`); clarabel's elastic QP takes every
/// QP whose linearization is inconsistent or whose method fails.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum QpChoice {
    /// By size and linear algebra (the table in the crate docs): dense
    /// path the dual active-set method (the cold first QP from
    /// `cold_qp_min_vars` variables by `cold_qp`), sparse path the solver of
    /// `sparse_qp` (clarabel) and the dual
    /// active-set method in its exact tail. `dual` is an alias.
    Auto,
    /// Every plain QP by the dense dual active-set method (block by block
    /// where option `qp_blocks` allows; on the sparse path on the dense
    /// copy of the model).
    ActiveSet,
    /// Every plain QP by the sparse interior-point method.
    Ipm,
    /// Clarabel's elastic QP only.
    Clarabel,
}

/// The solver of the dense path's cold QP (option `cold_qp`): its active
/// set starts the dual active-set QPs after it (docs/solvers.md, "Cold
/// QP").
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum ColdQp {
    /// The sparse interior-point method ([`crate::ipm_qp`]).
    Ipm,
    /// Clarabel on the plain QP.
    Clarabel,
    /// The dual active-set method from the unconstrained minimum.
    ActiveSet,
}

/// The solver of the sparse path's plain QP (option `sparse_qp`; the
/// exact tail takes the dual active-set method).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum SparseQp {
    /// Clarabel on the plain QP.
    Clarabel,
    /// The sparse interior-point method ([`crate::ipm_qp`]).
    Ipm,
}

/// Dense (dense Cholesky tests, dual active-set QP) or sparse (sparse
/// Cholesky tests, sparse interior-point QP) linear algebra; `Auto` picks
/// sparse from [`SPARSE_AUTO_N`] variables on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum LinAlg {
    Dense,
    Sparse,
    Auto,
}

/// Largest screening radius of the sparse path (scaled units; the row
/// generation adds the rows the step violates): rows far from their
/// bounds would only fill the sparse factor.
pub(super) const SPARSE_MAX_RADIUS: f64 = 0.01;

/// Variables from which `linear_algebra = auto` chooses the sparse path
/// (65 aircraft at m = 20; the dense Hessian of 4000 variables takes
/// 128 MB): the dense path is faster on every fleet measured
/// (docs/solvers.md, "Linear algebra `auto`").
pub(super) const SPARSE_AUTO_N: usize = 4000;

/// The sparse path switches to its exact tail ([`SqpRun::exact_tail`]) at
/// the first iterate with a violation at most `TAIL_VIOL` and a scaled
/// stationarity at most `TAIL_STAT`.
pub(super) const TAIL_VIOL: f64 = 1e-6;
pub(super) const TAIL_STAT: f64 = 1e-2;
/// Largest violation at which a stationary iterate takes a feasibility
/// step ([`SqpRun::feasibility_step`]).
pub(super) const FEASIBILITY_STEP_MAX_VIOL: f64 = 1e-2;

/// The defaults: the only copy (the option table's default column is tested
/// against it).
impl Default for Options {
    fn default() -> Self {
        Options {
            qp: QpChoice::Auto,
            qp_blocks: true,
            cold_qp: ColdQp::Ipm,
            cold_qp_min_vars: 1000,
            sparse_qp: SparseQp::Clarabel,
            screening: true,
            soc: true,
            eigen: true,
            reduced: false,
            convexify: true,
            convexify_max_viol: 1e-2,
            filter: true,
            penalty_init: 1.0,
            penalty_max: 1e10,
            elastic_radius: 1.0,
            feasibility_steps: true,
            linalg: LinAlg::Auto,
            reach_trim: true,
            initial_radius: 1.0,
            warm_active_set: true,
            step_box: true,
        }
    }
}

impl Options {
    /// The SQP's options through the shared table ([`crate::options::SQP`]):
    /// an unknown key or a bad value is an error listing the known keys.
    pub(super) fn parse(s: &Settings) -> Result<Self, SolverError> {
        let mut o = Options::default();
        for (spec, v) in crate::options::parse("sqp", &s.options)? {
            match spec.name {
                "screening" => o.screening = v.as_bool(),
                "qp" => {
                    o.qp = match v.as_str() {
                        "active_set" => QpChoice::ActiveSet,
                        "ipm" => QpChoice::Ipm,
                        "clarabel" => QpChoice::Clarabel,
                        _ => QpChoice::Auto,
                    }
                }
                "qp_blocks" => o.qp_blocks = v.as_bool(),
                "cold_qp" => {
                    o.cold_qp = match v.as_str() {
                        "ipm" => ColdQp::Ipm,
                        "clarabel" => ColdQp::Clarabel,
                        _ => ColdQp::ActiveSet,
                    }
                }
                "sparse_qp" => {
                    o.sparse_qp = match v.as_str() {
                        "ipm" => SparseQp::Ipm,
                        _ => SparseQp::Clarabel,
                    }
                }
                "cold_qp_min_vars" => o.cold_qp_min_vars = v.as_f64() as usize,
                "second_order_correction" => o.soc = v.as_bool(),
                "convexify" => o.convexify = v.as_bool(),
                "convexify_max_viol" => o.convexify_max_viol = v.as_f64(),
                "hessian_modification" => {
                    o.eigen = v.as_str() != "shift";
                    o.reduced = v.as_str() == "reduced";
                }
                "line_search" => o.filter = v.as_str() == "filter",
                "penalty_init" => o.penalty_init = v.as_f64(),
                "penalty_max" => o.penalty_max = v.as_f64(),
                "elastic_step_bound" => o.elastic_radius = v.as_f64(),
                "feasibility_steps" => o.feasibility_steps = v.as_bool(),
                "linear_algebra" => {
                    o.linalg = match v.as_str() {
                        "dense" => LinAlg::Dense,
                        "sparse" => LinAlg::Sparse,
                        _ => LinAlg::Auto,
                    }
                }
                "elastic_reach_trim" => o.reach_trim = v.as_bool(),
                "initial_screening_radius" => o.initial_radius = v.as_f64(),
                "warm_active_set" => o.warm_active_set = v.as_bool(),
                "step_box" => o.step_box = v.as_bool(),
                other => unreachable!("sqp option table and parser disagree on `{other}`"),
            }
        }
        if o.penalty_max < o.penalty_init {
            return Err(SolverError::InvalidSetting {
                name: "penalty_max",
                reason: format!("must be >= penalty_init ({})", o.penalty_init),
            });
        }
        Ok(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_option_tables_defaults_are_the_struct_defaults() {
        let mut s = Settings::default();
        for o in crate::options::SQP {
            s = s.with_option(o.name, o.default);
        }
        assert_eq!(Options::parse(&s).unwrap(), Options::default());
    }

    #[test]
    fn qp_values_select_their_method_and_dual_is_an_alias_of_auto() {
        let qp = |v: &str| Options::parse(&Settings::default().with_option("qp", v)).map(|o| o.qp);
        assert_eq!(qp("auto").unwrap(), QpChoice::Auto);
        assert_eq!(qp("dual").unwrap(), QpChoice::Auto);
        assert_eq!(qp("active_set").unwrap(), QpChoice::ActiveSet);
        assert_eq!(qp("ipm").unwrap(), QpChoice::Ipm);
        assert_eq!(qp("clarabel").unwrap(), QpChoice::Clarabel);
        assert!(qp("qpoases").is_err());
        let cold = |v: &str| {
            Options::parse(&Settings::default().with_option("cold_qp", v)).map(|o| o.cold_qp)
        };
        assert_eq!(cold("ipm").unwrap(), ColdQp::Ipm);
        assert_eq!(cold("clarabel").unwrap(), ColdQp::Clarabel);
        assert_eq!(cold("active_set").unwrap(), ColdQp::ActiveSet);
        assert_eq!(cold("dual").unwrap(), ColdQp::ActiveSet);
        assert!(cold("qpoases").is_err());
        let sparse = |v: &str| {
            Options::parse(&Settings::default().with_option("sparse_qp", v)).map(|o| o.sparse_qp)
        };
        assert_eq!(sparse("clarabel").unwrap(), SparseQp::Clarabel);
        assert_eq!(sparse("ipm").unwrap(), SparseQp::Ipm);
        assert!(sparse("dual").is_err());
    }
}
