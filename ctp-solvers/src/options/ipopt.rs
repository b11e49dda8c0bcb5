//! Ipopt's options: the table ctp accepts ([`IPOPT`]) and the values ctp
//! sets itself ([`IpoptOptions`], the only copy of each; the table's
//! default column is tested against it).
//!
//! Ipopt's options are its own (Waechter and Biegler 2006; the Ipopt 3.11
//! options reference): ctp passes the shared [`Settings`] (tolerances,
//! limits, print level), a few defaults of its own, each measured on the
//! bundled and generated scenarios (see the table's notes), and the
//! warm-start options when it starts from given multipliers.

use super::{spec, Kind, Spec, COUNT, NONNEG, POS, REAL};
use crate::api::Settings;

/// A value handed to Ipopt with its Ipopt type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IpoptValue<'a> {
    /// `AddIpoptIntOption`.
    Int(i32),
    /// `AddIpoptNumOption`.
    Num(f64),
    /// `AddIpoptStrOption`.
    Str(&'a str),
}

/// On which starts ctp sets an option.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum When {
    /// Every solve.
    Always,
    /// Solves without given multipliers.
    Cold,
    /// Solves from given multipliers (`Settings::warm_start` with a
    /// [`crate::WarmStart`]).
    Warm,
}

/// One option ctp sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CtpOption {
    /// Ipopt's name.
    pub name: &'static str,
    /// The value.
    pub value: IpoptValue<'static>,
    /// On which starts.
    pub when: When,
    /// Taken from the shared [`Settings`] (tolerances, limits, print
    /// level), not a default of ctp's.
    pub from_settings: bool,
}

/// The values ctp gives Ipopt besides the shared [`Settings`]: the only
/// copy of each (`Default`).
#[derive(Clone, Debug, PartialEq)]
pub struct IpoptOptions {
    /// Ipopt's `print_level` for ctp's print levels 0, 1 and 2 or more.
    pub print_levels: [i32; 3],
    /// Magnitude of Ipopt's infinite bounds (`nlp_{lower,upper}_bound_inf`):
    /// infinite bounds are handed over as `-bound_inf` / `bound_inf`.
    pub bound_inf: f64,
    /// `mumps_pivot_order`: SCOTCH.
    pub mumps_pivot_order: i32,
    /// `mumps_mem_percent`: Ipopt asks for 1000 % more working space than
    /// MUMPS's estimate, and filling those pages took about a sixth of the
    /// solve on scenario 2 (every row: 2.18 -> 1.81 s with 100 %); when the
    /// space runs short, Ipopt raises it and factors again.
    pub mumps_mem_percent: i32,
    /// `perturb_inc_fact`: the Hessian of the Lagrangian is indefinite in
    /// most iterations (scenario 2: 133 of 166); raising the regularization
    /// by 3x instead of 8x per failed inertia test regularizes less: 36 /
    /// 57 / 40 / 72 iterations instead of 46 / 60 / 82 / 93 on the single
    /// solves of scenarios 1, 2 and 4 and 8 generated aircraft.
    pub perturb_inc_fact: f64,
    /// `mu_strategy` of a cold start: the adaptive barrier update takes a
    /// third to two thirds of the monotone one's iterations on the bundled
    /// and generated scenarios; a warm start (small `mu_init`) keeps
    /// Ipopt's monotone update, which is quicker there.
    pub cold_mu_strategy: &'static str,
    /// `warm_start_bound_push` of a warm start: a point near the solution
    /// is not pushed away from its bounds.
    pub warm_bound_push: f64,
    /// `warm_start_mult_bound_push` of a warm start.
    pub warm_mult_bound_push: f64,
    /// `mu_init` of a warm start.
    pub warm_mu_init: f64,
}

impl Default for IpoptOptions {
    fn default() -> Self {
        IpoptOptions {
            print_levels: [0, 5, 7],
            bound_inf: 1e19,
            mumps_pivot_order: 3,
            mumps_mem_percent: 100,
            perturb_inc_fact: 3.0,
            cold_mu_strategy: "adaptive",
            warm_bound_push: 1e-6,
            warm_mult_bound_push: 1e-6,
            warm_mu_init: 1e-6,
        }
    }
}

impl IpoptOptions {
    /// Every option ctp sets for `settings`, in the order it sets them
    /// (the caller's `--option` values come after and win).
    pub fn ctp_options(&self, settings: &Settings) -> Vec<CtpOption> {
        use IpoptValue::{Int, Num, Str};
        let print_level = self.print_levels[usize::from(settings.print_level.min(2))];
        let max_iter = i32::try_from(settings.max_iterations).unwrap_or(i32::MAX);
        let from = |name, value| CtpOption {
            name,
            value,
            when: When::Always,
            from_settings: true,
        };
        let own = |name, value, when| CtpOption {
            name,
            value,
            when,
            from_settings: false,
        };
        vec![
            own("sb", Str("yes"), When::Always),
            from("print_level", Int(print_level)),
            from("tol", Num(settings.optimality_tol)),
            from("constr_viol_tol", Num(settings.feasibility_tol)),
            from("max_iter", Int(max_iter)),
            from("max_cpu_time", Num(settings.time_limit_s)),
            own("nlp_lower_bound_inf", Num(-self.bound_inf), When::Always),
            own("nlp_upper_bound_inf", Num(self.bound_inf), When::Always),
            own(
                "mumps_pivot_order",
                Int(self.mumps_pivot_order),
                When::Always,
            ),
            own(
                "mumps_mem_percent",
                Int(self.mumps_mem_percent),
                When::Always,
            ),
            own("perturb_inc_fact", Num(self.perturb_inc_fact), When::Always),
            own("warm_start_init_point", Str("yes"), When::Warm),
            own(
                "warm_start_bound_push",
                Num(self.warm_bound_push),
                When::Warm,
            ),
            own(
                "warm_start_mult_bound_push",
                Num(self.warm_mult_bound_push),
                When::Warm,
            ),
            own("mu_init", Num(self.warm_mu_init), When::Warm),
            own("mu_strategy", Str(self.cold_mu_strategy), When::Cold),
        ]
    }

    /// The options ctp sets on a cold (`warm == false`) or warm start.
    pub fn for_start(&self, settings: &Settings, warm: bool) -> Vec<CtpOption> {
        let start = if warm { When::Warm } else { When::Cold };
        self.ctp_options(settings)
            .into_iter()
            .filter(|o| o.when == When::Always || o.when == start)
            .collect()
    }
}

/// The Ipopt options ctp accepts (`ipopt`): the ones ctp sets itself
/// ([`IpoptOptions::ctp_options`]; a value given here overrides ctp's) and
/// common Ipopt 3.11 options, each with its Ipopt type. The default column
/// is the value a solve runs with: for an option ctp sets, ctp's
/// (`settings`: from the shared [`Settings`]; `cold:` / `warm:` on cold
/// and warm starts), tested against [`IpoptOptions`]; else Ipopt's own.
pub const IPOPT: &[Spec] = &[
    // termination
    spec(
        "tol",
        POS,
        "settings",
        "desired convergence tolerance (ctp: optimality_tol)",
    ),
    spec(
        "max_iter",
        COUNT,
        "settings",
        "iteration limit (ctp: max_iterations)",
    ),
    spec(
        "max_cpu_time",
        POS,
        "settings",
        "CPU-time limit in s (ctp: time_limit_s)",
    ),
    spec(
        "constr_viol_tol",
        POS,
        "settings",
        "absolute constraint-violation tolerance (ctp: feasibility_tol)",
    ),
    spec(
        "dual_inf_tol",
        POS,
        "1",
        "absolute dual-infeasibility tolerance",
    ),
    spec(
        "compl_inf_tol",
        POS,
        "1e-4",
        "absolute complementarity tolerance",
    ),
    spec(
        "acceptable_tol",
        POS,
        "1e-6",
        "'acceptable' convergence tolerance",
    ),
    spec(
        "acceptable_iter",
        COUNT,
        "15",
        "acceptable iterates in a row before stopping",
    ),
    spec(
        "acceptable_constr_viol_tol",
        POS,
        "1e-2",
        "'acceptable' constraint-violation tolerance",
    ),
    spec(
        "acceptable_dual_inf_tol",
        POS,
        "1e10",
        "'acceptable' dual-infeasibility tolerance",
    ),
    spec(
        "acceptable_compl_inf_tol",
        POS,
        "1e-2",
        "'acceptable' complementarity tolerance",
    ),
    spec(
        "acceptable_obj_change_tol",
        NONNEG,
        "1e20",
        "'acceptable' relative objective change",
    ),
    spec(
        "diverging_iterates_tol",
        POS,
        "1e20",
        "iterates above this are taken as diverging",
    ),
    // output
    spec(
        "print_level",
        Kind::Int { min: 0, max: 12 },
        "settings",
        "output verbosity (ctp maps its print_level 0/1/2 to 0/5/7)",
    ),
    spec(
        "print_user_options",
        Kind::YesNo,
        "no",
        "print the options set by the user",
    ),
    spec(
        "print_options_documentation",
        Kind::YesNo,
        "no",
        "print every Ipopt option",
    ),
    spec(
        "print_timing_statistics",
        Kind::YesNo,
        "no",
        "print where Ipopt spent its time (function evaluations, linear solver)",
    ),
    spec(
        "print_frequency_iter",
        Kind::Int {
            min: 1,
            max: i32::MAX as i64,
        },
        "1",
        "print every n-th iteration",
    ),
    spec("output_file", Kind::Text, "-", "file for Ipopt's output"),
    spec(
        "file_print_level",
        Kind::Int { min: 0, max: 12 },
        "5",
        "verbosity of output_file",
    ),
    spec(
        "sb",
        Kind::YesNo,
        "yes",
        "suppress Ipopt's banner (set by ctp)",
    ),
    // barrier parameter
    spec(
        "mu_strategy",
        Kind::Choice(&["monotone", "adaptive"]),
        "cold: adaptive, warm: monotone",
        "barrier-parameter update strategy (ctp sets the cold starts'; Ipopt's default monotone)",
    ),
    spec(
        "mu_oracle",
        Kind::Choice(&["probing", "loqo", "quality-function"]),
        "quality-function",
        "oracle of the adaptive strategy",
    ),
    spec(
        "mu_init",
        POS,
        "cold: 0.1, warm: 1e-6",
        "initial barrier parameter (ctp sets the warm starts'; Ipopt's default 0.1)",
    ),
    spec("mu_min", POS, "1e-11", "smallest barrier parameter"),
    spec(
        "mu_max",
        POS,
        "1e5",
        "largest barrier parameter (adaptive strategy)",
    ),
    spec(
        "mu_target",
        NONNEG,
        "0",
        "target value of the barrier parameter",
    ),
    spec(
        "barrier_tol_factor",
        POS,
        "10",
        "factor of mu in the barrier stop test",
    ),
    spec(
        "adaptive_mu_globalization",
        Kind::Choice(&["kkt-error", "obj-constr-filter", "never-monotone-mode"]),
        "obj-constr-filter",
        "globalization of the adaptive strategy",
    ),
    spec(
        "mehrotra_algorithm",
        Kind::YesNo,
        "no",
        "Mehrotra's predictor-corrector (LPs/QPs)",
    ),
    // initialization
    spec(
        "bound_push",
        POS,
        "1e-2",
        "minimum absolute distance of the start from the bounds",
    ),
    spec(
        "bound_frac",
        Kind::Real {
            min: 0.0,
            max: 0.5,
            open_min: true,
        },
        "1e-2",
        "minimum relative distance of the start from the bounds",
    ),
    spec("slack_bound_push", POS, "1e-2", "bound_push for slacks"),
    spec(
        "slack_bound_frac",
        Kind::Real {
            min: 0.0,
            max: 0.5,
            open_min: true,
        },
        "1e-2",
        "bound_frac for slacks",
    ),
    spec(
        "bound_relax_factor",
        NONNEG,
        "1e-8",
        "relative relaxation of the bounds",
    ),
    spec(
        "honor_original_bounds",
        Kind::YesNo,
        "yes",
        "project the final point onto the original bounds",
    ),
    spec("bound_mult_init_val", POS, "1", "initial bound multipliers"),
    spec(
        "constr_mult_init_max",
        NONNEG,
        "1000",
        "largest initial constraint multiplier",
    ),
    spec(
        "warm_start_init_point",
        Kind::YesNo,
        "cold: no, warm: yes",
        "start from the given multipliers (ctp sets the warm starts')",
    ),
    spec(
        "warm_start_bound_push",
        POS,
        "warm: 1e-6",
        "bound_push on warm starts (ctp sets the warm starts'; Ipopt's default 1e-3)",
    ),
    spec(
        "warm_start_bound_frac",
        Kind::Real {
            min: 0.0,
            max: 0.5,
            open_min: true,
        },
        "1e-3",
        "bound_frac on warm starts",
    ),
    spec(
        "warm_start_mult_bound_push",
        POS,
        "warm: 1e-6",
        "push of the bound multipliers on warm starts (ctp sets the warm starts'; Ipopt's default 1e-3)",
    ),
    spec(
        "warm_start_slack_bound_push",
        POS,
        "1e-3",
        "slack_bound_push on warm starts",
    ),
    spec(
        "warm_start_slack_bound_frac",
        Kind::Real {
            min: 0.0,
            max: 0.5,
            open_min: true,
        },
        "1e-3",
        "slack_bound_frac on warm starts",
    ),
    // problem
    spec(
        "nlp_lower_bound_inf",
        REAL,
        "-1e19",
        "lower bounds below this are -inf (set by ctp, which hands infinite bounds to Ipopt as this)",
    ),
    spec(
        "nlp_upper_bound_inf",
        REAL,
        "1e19",
        "upper bounds above this are +inf (set by ctp, which hands infinite bounds to Ipopt as this)",
    ),
    spec(
        "fixed_variable_treatment",
        Kind::Choice(&["make_parameter", "make_constraint", "relax_bounds"]),
        "make_parameter",
        "how variables with equal bounds are handled",
    ),
    spec(
        "jac_c_constant",
        Kind::YesNo,
        "no",
        "equality constraints are linear",
    ),
    spec(
        "jac_d_constant",
        Kind::YesNo,
        "no",
        "inequality constraints are linear",
    ),
    spec("hessian_constant", Kind::YesNo, "no", "the problem is a QP"),
    spec(
        "check_derivatives_for_naninf",
        Kind::YesNo,
        "no",
        "check derivatives for NaN/inf",
    ),
    // scaling
    spec(
        "nlp_scaling_method",
        Kind::Choice(&[
            "none",
            "user-scaling",
            "gradient-based",
            "equilibration-based",
        ]),
        "gradient-based",
        "problem scaling",
    ),
    spec(
        "nlp_scaling_max_gradient",
        POS,
        "100",
        "largest gradient after gradient-based scaling",
    ),
    spec(
        "obj_scaling_factor",
        REAL,
        "1",
        "objective scaling factor (negative: maximize)",
    ),
    // Hessian
    spec(
        "hessian_approximation",
        Kind::Choice(&["exact", "limited-memory"]),
        "exact",
        "exact Hessian or L-BFGS",
    ),
    spec("limited_memory_max_history", COUNT, "6", "L-BFGS memory"),
    // line search
    spec(
        "line_search_method",
        Kind::Choice(&["filter", "cg-penalty", "penalty"]),
        "filter",
        "globalization method",
    ),
    spec(
        "alpha_for_y",
        Kind::Choice(&[
            "primal",
            "bound-mult",
            "min",
            "max",
            "full",
            "min-dual-infeas",
            "safer-min-dual-infeas",
            "primal-and-full",
            "dual-and-full",
            "acceptor",
        ]),
        "primal",
        "step size of the constraint multipliers",
    ),
    spec(
        "recalc_y",
        Kind::YesNo,
        "no",
        "recompute the constraint multipliers by least squares",
    ),
    spec(
        "max_soc",
        COUNT,
        "4",
        "largest number of second-order corrections",
    ),
    spec(
        "watchdog_shortened_iter_trigger",
        COUNT,
        "10",
        "shortened steps that trigger the watchdog",
    ),
    spec(
        "accept_every_trial_step",
        Kind::YesNo,
        "no",
        "accept every trial step (no line search)",
    ),
    spec(
        "kappa_d",
        NONNEG,
        "1e-5",
        "weight of the linear damping term",
    ),
    // restoration
    spec(
        "expect_infeasible_problem",
        Kind::YesNo,
        "no",
        "enable heuristics for infeasible problems",
    ),
    spec(
        "start_with_resto",
        Kind::YesNo,
        "no",
        "start in the restoration phase",
    ),
    spec(
        "required_infeasibility_reduction",
        Kind::Real {
            min: 0.0,
            max: 1.0,
            open_min: false,
        },
        "0.9",
        "infeasibility reduction required by the restoration phase",
    ),
    // linear solver
    spec(
        "linear_solver",
        Kind::Choice(&[
            "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "wsmp", "mumps", "custom",
        ]),
        "mumps",
        "linear solver (Debian's build has mumps only)",
    ),
    spec(
        "mumps_mem_percent",
        COUNT,
        "100",
        "MUMPS working-space increase, percent (Ipopt's default 1000; set by ctp, and Ipopt raises it when the space runs short)",
    ),
    spec(
        "perturb_inc_fact",
        Kind::Real {
            min: 1.0,
            max: f64::MAX,
            open_min: true,
        },
        "3",
        "growth factor of the Hessian regularization while the inertia is wrong (Ipopt's default 8; set by ctp: fewer iterations on the bundled and generated scenarios)",
    ),
    spec(
        "mumps_pivot_order",
        Kind::Int { min: 0, max: 7 },
        "3",
        "MUMPS fill-reducing ordering: 0 AMD, 2 AMF, 3 SCOTCH, 4 PORD, 5 METIS, 6 QAMD, 7 automatic (Ipopt's default); set by ctp to SCOTCH: single solves at N_c = 100 1.8-3x faster, small cases of 2-3 aircraft at N_c 25-50 up to 1.6x slower; SCOTCH's random state is reset before each solve)",
    ),
    spec(
        "mumps_pivtol",
        Kind::Real {
            min: 0.0,
            max: 1.0,
            open_min: false,
        },
        "1e-6",
        "MUMPS pivot tolerance",
    ),
    spec(
        "max_refinement_steps",
        COUNT,
        "10",
        "largest number of iterative-refinement steps",
    ),
    spec(
        "min_refinement_steps",
        COUNT,
        "1",
        "smallest number of iterative-refinement steps",
    ),
    // checks
    spec(
        "derivative_test",
        Kind::Choice(&["none", "first-order", "second-order", "only-second-order"]),
        "none",
        "finite-difference derivative test at the start",
    ),
    spec(
        "derivative_test_tol",
        POS,
        "1e-4",
        "relative tolerance of the derivative test",
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the table's text `col` states `value`.
    fn states(col: &str, value: IpoptValue<'_>) -> bool {
        match value {
            IpoptValue::Int(i) => col.parse::<i64>() == Ok(i64::from(i)),
            IpoptValue::Num(x) => col.parse::<f64>() == Ok(x),
            IpoptValue::Str(s) => col == s,
        }
    }

    #[test]
    fn the_table_states_every_value_ctp_sets_and_no_other() {
        let ctp = IpoptOptions::default();
        let set = ctp.ctp_options(&Settings::default());
        for o in &set {
            let spec = IPOPT
                .iter()
                .find(|s| s.name == o.name)
                .unwrap_or_else(|| panic!("ctp sets `{}`, which the table lacks", o.name));
            assert!(spec.doc.contains("ctp"), "`{}`: {}", o.name, spec.doc);
            let col = spec.default;
            let ok = match (o.from_settings, o.when) {
                (true, _) => col == "settings",
                (false, When::Always) => states(col, o.value),
                (false, when) => {
                    let tag = if when == When::Cold {
                        "cold: "
                    } else {
                        "warm: "
                    };
                    col.split(", ")
                        .find_map(|part| part.strip_prefix(tag))
                        .is_some_and(|v| states(v, o.value))
                }
            };
            assert!(ok, "`{}`: the table says `{col}`, ctp sets {:?}", o.name, o);
            // and the value parses as the table's type
            if !o.from_settings {
                let raw = match o.value {
                    IpoptValue::Int(i) => i.to_string(),
                    IpoptValue::Num(x) => x.to_string(),
                    IpoptValue::Str(s) => s.to_string(),
                };
                assert!(super::super::parse_value(spec, &raw).is_ok(), "{}", o.name);
            }
        }
        for spec in IPOPT {
            let claims = spec.doc.contains("ctp")
                || spec.default == "settings"
                || spec.default.contains("cold: ")
                || spec.default.contains("warm: ");
            assert_eq!(
                claims,
                set.iter().any(|o| o.name == spec.name),
                "`{}`: the table says ctp sets it iff ctp does ({})",
                spec.name,
                spec.doc
            );
        }
        let pl = IPOPT.iter().find(|s| s.name == "print_level").unwrap();
        let [a, b, c] = ctp.print_levels;
        assert!(
            pl.doc.contains(&format!("0/1/2 to {a}/{b}/{c}")),
            "{}",
            pl.doc
        );
    }

    #[test]
    fn cold_and_warm_starts_set_their_own_options() {
        let ctp = IpoptOptions::default();
        let s = Settings::default()
            .with_max_iterations(7)
            .with_print_level(3);
        let names =
            |warm| -> Vec<&str> { ctp.for_start(&s, warm).iter().map(|o| o.name).collect() };
        assert!(names(false).contains(&"mu_strategy") && !names(false).contains(&"mu_init"));
        assert!(names(true).contains(&"mu_init") && !names(true).contains(&"mu_strategy"));
        let get = |name| {
            ctp.for_start(&s, false)
                .into_iter()
                .find(|o| o.name == name)
                .unwrap()
                .value
        };
        assert_eq!(get("max_iter"), IpoptValue::Int(7));
        assert_eq!(get("print_level"), IpoptValue::Int(7));
    }
}
