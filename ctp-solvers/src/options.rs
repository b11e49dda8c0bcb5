//! Backend options (`Settings::options`): one table of known keys per
//! backend and one policy for all of them.
//!
//! Every backend reads its `KEY=VALUE` pairs through [`parse`] with its own
//! table ([`table`]): a key the table does not know, or a value of the wrong
//! type or outside the allowed range, is a [`SolverError::InvalidSetting`]
//! whose message lists every known key of that backend. Each backend's
//! `check_settings` runs the same parse, so a bad option is reported before
//! any problem is built (the CLI exits with code 2).
//!
//! The Ipopt table holds the options ctp itself sets plus a list of common
//! Ipopt 3.11 options with their Ipopt types ([`IPOPT`]); an option that is
//! not in it is rejected like an unknown SQP option, and every accepted value
//! is handed to Ipopt with its declared type (integer, number or string).

use crate::api::SolverError;

/// The type and allowed values of an option.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// `true`/`false` (also `yes`/`no`, `1`/`0`, `on`/`off`).
    Bool,
    /// Ipopt's string options `yes`/`no` (also `true`/`false`); passed on
    /// as the string `yes` or `no`.
    YesNo,
    /// A finite real number in `[min, max]`; `open_min` excludes `min`.
    Real {
        /// Lower end.
        min: f64,
        /// Upper end.
        max: f64,
        /// `min` itself is not allowed.
        open_min: bool,
    },
    /// An integer in `[min, max]`.
    Int {
        /// Lower end.
        min: i64,
        /// Upper end.
        max: i64,
    },
    /// One of a fixed list of words.
    Choice(&'static [&'static str]),
    /// Any non-empty text (e.g. a file name).
    Text,
}

/// A real number > 0.
const POS: Kind = Kind::Real {
    min: 0.0,
    max: f64::MAX,
    open_min: true,
};
/// A real number >= 0.
const NONNEG: Kind = Kind::Real {
    min: 0.0,
    max: f64::MAX,
    open_min: false,
};
/// Any finite real number.
const REAL: Kind = Kind::Real {
    min: f64::MIN,
    max: f64::MAX,
    open_min: false,
};
/// An integer >= 0.
const COUNT: Kind = Kind::Int {
    min: 0,
    max: i32::MAX as i64,
};

impl Kind {
    /// How the allowed values read in messages and tables.
    pub fn describe(&self) -> String {
        match self {
            Kind::Bool => "true|false".into(),
            Kind::YesNo => "yes|no".into(),
            Kind::Real { min, max, open_min } => {
                let lo = if *min == f64::MIN { None } else { Some(*min) };
                let hi = if *max == f64::MAX { None } else { Some(*max) };
                match (lo, hi) {
                    (None, None) => "real".into(),
                    (Some(l), None) if *open_min => format!("real > {l}"),
                    (Some(l), None) => format!("real >= {l}"),
                    (Some(l), Some(h)) if *open_min => format!("real in ({l}, {h}]"),
                    (Some(l), Some(h)) => format!("real in [{l}, {h}]"),
                    (None, Some(h)) => format!("real <= {h}"),
                }
            }
            Kind::Int { min, max } => {
                if *max == i32::MAX as i64 {
                    format!("integer >= {min}")
                } else {
                    format!("integer in [{min}, {max}]")
                }
            }
            Kind::Choice(words) => words.join("|"),
            Kind::Text => "text".into(),
        }
    }
}

/// One known option of a backend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spec {
    /// Key.
    pub name: &'static str,
    /// Type and allowed values.
    pub kind: Kind,
    /// Default as text (`-` when the backend's own default applies).
    pub default: &'static str,
    /// One-line description.
    pub doc: &'static str,
}

/// A parsed option value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// [`Kind::Bool`].
    Bool(bool),
    /// [`Kind::Real`].
    Real(f64),
    /// [`Kind::Int`].
    Int(i64),
    /// [`Kind::YesNo`] (`yes`/`no`), [`Kind::Choice`] and [`Kind::Text`].
    Text(String),
}

impl Value {
    /// The number of a real or integer value.
    pub fn as_f64(&self) -> f64 {
        match self {
            Value::Real(x) => *x,
            Value::Int(i) => *i as f64,
            Value::Bool(b) => f64::from(u8::from(*b)),
            Value::Text(_) => f64::NAN,
        }
    }
    /// The flag of a boolean value.
    pub fn as_bool(&self) -> bool {
        match self {
            Value::Bool(b) => *b,
            Value::Text(t) => t == "yes",
            other => other.as_f64() != 0.0,
        }
    }
    /// The text of a word or text value.
    pub fn as_str(&self) -> &str {
        match self {
            Value::Text(t) => t,
            _ => "",
        }
    }
}

const fn spec(name: &'static str, kind: Kind, default: &'static str, doc: &'static str) -> Spec {
    Spec {
        name,
        kind,
        default,
        doc,
    }
}

/// Options of the built-in SQP (`sqp`).
pub const SQP: &[Spec] = &[
    spec(
        "qp",
        Kind::Choice(&["auto", "active_set", "ipm", "clarabel", "dual"]),
        "auto",
        "the plain QP's method: auto by size and linear algebra (the selection table in docs/solvers.md: the dense dual active-set method, the first QP of a cold start from 1000 variables by the interior-point method (cold_qp), on the sparse path clarabel (sparse_qp) and the dual active-set method in its exact tail); active_set the dense dual active-set method for every QP (block by block with qp_blocks; on the sparse path on a dense copy of the model); ipm the sparse interior-point QP for every QP; clarabel clarabel's elastic QP only. Every method but clarabel hands an inconsistent linearization or a failure to clarabel's elastic QP; dual is an alias of auto",
    ),
    spec(
        "screening",
        Kind::Bool,
        "true",
        "give the clarabel QP only the rows that can be active (all rows are checked after each QP)",
    ),
    spec(
        "second_order_correction",
        Kind::Bool,
        "true",
        "second-order correction step when the filter rejects a full step",
    ),
    spec(
        "hessian_modification",
        Kind::Choice(&["eigen", "reduced", "shift"]),
        "eigen",
        "how the dense path makes an indefinite exact Hessian positive definite: eigen raises the eigenvalues below a floor (1e-8 of the largest diagonal) to their absolute value, per connected block, leaving every other direction exact (near feasibility, l1 violation up to convexify_max_viol, the blocks that rho J_A'J_A makes positive definite take that instead, with convexify); reduced is eigen with, near feasibility (with convexify), the smallest positive semidefinite term in the range of the active rows' gradients in place of rho J_A'J_A, so that the reduced Hessian on their null space stays exact (docs/solvers.md); shift adds rho J_A'J_A (option convexify) and delta I; the sparse path always shifts",
    ),
    spec(
        "convexify",
        Kind::Bool,
        "true",
        "add rho J_A'J_A over the active rows: with hessian_modification = shift before the diagonal shift; with eigen on the blocks that are not positive definite, at iterates with an l1 violation up to convexify_max_viol (the eigenvalue modification where that fails)",
    ),
    spec(
        "convexify_max_viol",
        NONNEG,
        "1e-2",
        "hessian_modification = eigen: the largest l1 violation at which convexify applies (its measured effect: docs/solvers.md)",
    ),
    spec(
        "line_search",
        Kind::Choice(&["filter", "merit"]),
        "filter",
        "filter line search, or the exact-penalty (l1 merit) line search",
    ),
    spec("penalty_init", POS, "1", "initial exact-penalty parameter"),
    spec(
        "penalty_max",
        POS,
        "1e10",
        "largest exact-penalty parameter (>= penalty_init)",
    ),
    spec(
        "feasibility_steps",
        Kind::Bool,
        "true",
        "at an iterate that is stationary and complementary within the tolerances but not feasible (violation at most 1e-2), solve the QP with the objective's gradient less the stationarity residual, -(J'lambda + z): a step that corrects the violation and leaves out what the residual would gain",
    ),
    spec(
        "elastic_step_bound",
        POS,
        "1",
        "bound on the infinity norm of the elastic QP's step (the QP of an inconsistent linearization), in the NLP's scaled variables (ctp's models: km for positions, 100 s for durations); a large value leaves only the line search's step bound",
    ),
    spec(
        "linear_algebra",
        Kind::Choice(&["dense", "sparse", "auto"]),
        "auto",
        "dense (dense Cholesky tests, dual active-set QP) or sparse (sparse Cholesky tests, the plain QP by sparse_qp, the dual active-set QP in the tail) linear algebra; auto: sparse from 4000 variables on",
    ),
    spec(
        "qp_blocks",
        Kind::Bool,
        "true",
        "solve the dual active-set QP block by block where the Hessian is block diagonal (per aircraft), tied by a dual Newton method on the equality rows across blocks, from 200 variables on (the solution is the same QP's)",
    ),
    spec(
        "cold_qp",
        Kind::Choice(&["ipm", "clarabel", "active_set", "dual"]),
        "ipm",
        "qp = auto, dense path, from cold_qp_min_vars variables on: the solver of the QP that has no active set to start from (the first of a cold start), whose active set starts the dual active-set QPs after it: the sparse interior-point method, clarabel, or the dual active-set method from the unconstrained minimum (dual is an alias of active_set)",
    ),
    spec(
        "sparse_qp",
        Kind::Choice(&["clarabel", "ipm"]),
        "clarabel",
        "qp = auto, sparse path (linear_algebra): the solver of the plain QP outside the exact tail: clarabel or the sparse interior-point method (their measured times: docs/solvers.md)",
    ),
    spec(
        "cold_qp_min_vars",
        COUNT,
        "1000",
        "variables from which cold_qp solves the cold QP (below it the dual active-set method does)",
    ),
    spec(
        "elastic_reach_trim",
        Kind::Bool,
        "true",
        "give the elastic QP only the rows within reach of its step bound (the row generation checks the others)",
    ),
    spec(
        "initial_screening_radius",
        POS,
        "1",
        "screening radius of the first iteration's QP, in the scaled variables (later ones: three times the last step; the row generation adds every omitted row the step violates)",
    ),
    spec(
        "warm_active_set",
        Kind::Bool,
        "true",
        "start each dual active-set QP from the last one's active set (the first of a warm-started solve from the warm multipliers'), else from the unconstrained minimum",
    ),
    spec(
        "step_box",
        Kind::Bool,
        "true",
        "after a backtracking line search bound the next QP's step by twice the accepted one (widened after full steps that reach it)",
    ),
];

/// Options of the augmented Lagrangian method (`alm`).
pub const ALM: &[Spec] = &[
    spec("rho_init", POS, "10", "initial penalty parameter"),
    spec("rho_max", POS, "1e12", "largest penalty parameter"),
    spec(
        "rho_factor",
        Kind::Real {
            min: 1.0,
            max: f64::MAX,
            open_min: true,
        },
        "10",
        "penalty growth factor when the violation does not fall enough",
    ),
    spec(
        "decrease_factor",
        Kind::Real {
            min: 0.0,
            max: 1.0,
            open_min: true,
        },
        "0.25",
        "required relative decrease of the violation per outer iteration",
    ),
    spec(
        "inner_max_iter",
        Kind::Int {
            min: 1,
            max: i32::MAX as i64,
        },
        "500",
        "iteration limit of each bound-constrained inner solve",
    ),
    spec(
        "hessian_modification",
        Kind::Choice(&["eigen", "shift"]),
        "eigen",
        "how the inner Newton step makes an indefinite Hessian of the Lagrangian positive definite: eigen raises the eigenvalues below a floor (1e-8 of the largest diagonal) to their absolute value, per connected block of its structure (blocks of up to 1000 variables; a larger one leaves the shift alone), leaving every other direction exact; shift adds tau I to the generalized Hessian (Ipopt's schedule)",
    ),
];

mod ipopt;
pub use ipopt::{CtpOption, IpoptOptions, IpoptValue, When, IPOPT};

/// The option table of a backend (`sqp`, `alm`, `ipopt`; `None` otherwise).
pub fn table(backend: &str) -> Option<&'static [Spec]> {
    match backend {
        "sqp" => Some(SQP),
        "alm" => Some(ALM),
        "ipopt" => Some(IPOPT),
        _ => None,
    }
}

/// The known keys of a table, comma-separated.
pub fn known_keys(table: &[Spec]) -> String {
    table.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
}

/// Parse one value against its spec.
pub fn parse_value(spec: &Spec, raw: &str) -> Result<Value, String> {
    let v = raw.trim();
    let bad = || format!("expected {}, got `{raw}`", spec.kind.describe());
    match spec.kind {
        Kind::Bool | Kind::YesNo => {
            let b = match v.to_ascii_lowercase().as_str() {
                "true" | "yes" | "1" | "on" => true,
                "false" | "no" | "0" | "off" => false,
                _ => return Err(bad()),
            };
            Ok(if spec.kind == Kind::Bool {
                Value::Bool(b)
            } else {
                Value::Text(if b { "yes" } else { "no" }.into())
            })
        }
        Kind::Real { min, max, open_min } => match v.parse::<f64>() {
            Ok(x) if x.is_finite() && x >= min && x <= max && !(open_min && x == min) => {
                Ok(Value::Real(x))
            }
            _ => Err(bad()),
        },
        Kind::Int { min, max } => match v.parse::<i64>() {
            Ok(i) if i >= min && i <= max => Ok(Value::Int(i)),
            _ => Err(bad()),
        },
        Kind::Choice(words) => {
            if words.contains(&v) {
                Ok(Value::Text(v.to_string()))
            } else {
                Err(bad())
            }
        }
        Kind::Text => {
            if v.is_empty() || v.contains('\0') {
                Err(bad())
            } else {
                Ok(Value::Text(v.to_string()))
            }
        }
    }
}

/// Parse every `(key, value)` of `options` against `backend`'s table, in
/// order (a later value of the same key wins when the caller applies them in
/// order). An unknown key or a bad value is an error naming the key and
/// listing the known keys.
pub fn parse(
    backend: &str,
    options: &[(String, String)],
) -> Result<Vec<(&'static Spec, Value)>, SolverError> {
    let table = table(backend).ok_or_else(|| {
        SolverError::Unavailable(format!("no option table for backend `{backend}`"))
    })?;
    options
        .iter()
        .map(|(k, v)| {
            let key = k.trim();
            let spec = table.iter().find(|s| s.name == key).ok_or_else(|| {
                SolverError::InvalidSetting {
                    name: "options",
                    reason: format!(
                        "unknown {backend} option `{key}` (known: {})",
                        known_keys(table)
                    ),
                }
            })?;
            let value = parse_value(spec, v).map_err(|why| SolverError::InvalidSetting {
                name: spec.name,
                reason: format!(
                    "{backend} option `{key}`: {why} (known {backend} options: {})",
                    known_keys(table)
                ),
            })?;
            Ok((spec, value))
        })
        .collect()
}

/// The option table of a backend as a markdown table (key, type and allowed
/// values, default, meaning), as in docs/options.md.
pub fn markdown(backend: &str) -> String {
    let mut s = String::from("| key | values | default | meaning |\n|---|---|---|---|\n");
    for o in table(backend).unwrap_or(&[]) {
        s += &format!(
            "| `{}` | {} | {} | {} |\n",
            o.name,
            o.kind.describe().replace('|', "\\|"),
            o.default,
            o.doc
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(kv: &[(&str, &str)]) -> Vec<(String, String)> {
        kv.iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn unknown_keys_and_bad_values_list_the_known_keys() {
        for backend in ["sqp", "alm", "ipopt"] {
            let e = parse(backend, &opts(&[("nonsense", "1")]))
                .unwrap_err()
                .to_string();
            assert!(e.contains("unknown") && e.contains("nonsense"), "{e}");
            let first = table(backend).unwrap()[0].name;
            assert!(e.contains(first), "{e} lists the known keys");
        }
        let e = parse("sqp", &opts(&[("qp", "qpoases")]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("auto|active_set|ipm|clarabel|dual") && e.contains("line_search"),
            "{e}"
        );
        let e = parse("ipopt", &opts(&[("tol", "abc")]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("tol") && e.contains("real > 0"), "{e}");
        assert!(parse("sqp", &opts(&[("qpp", "dual")])).is_err());
        assert!(parse("alm", &opts(&[("inner_max_iter", "2.5")])).is_err());
        assert!(parse("alm", &opts(&[("rho_factor", "1")])).is_err());
        assert!(parse("ipopt", &opts(&[("print_level", "13")])).is_err());
        assert!(parse("ipopt", &opts(&[("bound_frac", "0.7")])).is_err());
        assert!(parse("ipopt", &opts(&[("tol", "inf")])).is_err());
        assert!(parse("ipopt", &opts(&[("tol", "NaN")])).is_err());
    }

    #[test]
    fn good_values_parse_with_their_types() {
        let p = parse(
            "ipopt",
            &opts(&[
                ("mu_strategy", "adaptive"),
                ("max_iter", "4"),
                ("tol", "1"),
                ("sb", "true"),
            ]),
        )
        .unwrap();
        assert_eq!(p[0].1, Value::Text("adaptive".into()));
        assert_eq!(p[1].1, Value::Int(4));
        assert_eq!(p[2].1, Value::Real(1.0));
        assert_eq!(p[3].1, Value::Text("yes".into()));
        let p = parse(
            "sqp",
            &opts(&[("screening", "off"), ("penalty_max", "1e6")]),
        )
        .unwrap();
        assert_eq!(p[0].1, Value::Bool(false));
        assert_eq!(p[1].1.as_f64(), 1e6);
    }

    #[test]
    fn tables_have_unique_documented_keys() {
        for backend in ["sqp", "alm", "ipopt"] {
            let t = table(backend).unwrap();
            for (i, s) in t.iter().enumerate() {
                assert!(!s.doc.is_empty() && !s.default.is_empty(), "{}", s.name);
                assert!(
                    t[..i].iter().all(|o| o.name != s.name),
                    "duplicate {}",
                    s.name
                );
            }
            assert_eq!(markdown(backend).lines().count(), t.len() + 2);
        }
    }
}
