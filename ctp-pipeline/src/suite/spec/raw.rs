//! The suite spec as written: raw structs read by serde derive, and leaf
//! types that each say in the spec's words what is wrong with a value
//! (the field path comes from `serde_path_to_error`).

use crate::generate::{Arrival, Layout};
use crate::quality::Mode;
use ctp_solvers::EvalBudget;
use serde::de::{self, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::Deserialize;
use serde_json::Value;
use std::collections::BTreeMap;

pub(super) fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

// ---------------------------------------------------------------------------
// Leaf types: each reads a JSON value and says in the spec's words what is
// wrong (the field path comes from serde_path_to_error).

pub(super) fn leaf<'de, D: Deserializer<'de>, T>(
    d: D,
    f: impl FnOnce(&Value) -> Result<T, String>,
) -> Result<T, D::Error> {
    let v = Value::deserialize(d)?;
    f(&v).map_err(de::Error::custom)
}

/// A non-empty string.
pub(super) struct Text(pub(super) String);
impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v {
            Value::String(s) if !s.trim().is_empty() => Ok(Text(s.clone())),
            Value::String(_) => Err("must not be empty".into()),
            v => Err(format!("expected a string, got {}", kind(v))),
        })
    }
}

/// A positive finite number.
pub(super) struct Positive(pub(super) f64);
impl<'de> Deserialize<'de> for Positive {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v {
            Value::Number(n) => match n.as_f64() {
                Some(x) if x.is_finite() && x > 0.0 => Ok(Positive(x)),
                _ => Err(format!("must be a positive number, got {n}")),
            },
            v => Err(format!("expected a number, got {}", kind(v))),
        })
    }
}

/// A finite number >= 0.
pub(super) struct NonNegative(pub(super) f64);
impl<'de> Deserialize<'de> for NonNegative {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v {
            Value::Number(n) => match n.as_f64() {
                Some(x) if x.is_finite() && x >= 0.0 => Ok(NonNegative(x)),
                _ => Err(format!("must be a non-negative number, got {n}")),
            },
            v => Err(format!("expected a number, got {}", kind(v))),
        })
    }
}

/// An integer >= 1.
pub(super) struct Count(pub(super) usize);
impl<'de> Deserialize<'de> for Count {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v.as_u64() {
            Some(n) if n >= 1 => Ok(Count(n as usize)),
            _ => Err(format!("expected a positive integer, got {v}")),
        })
    }
}

/// `true` or `false`.
pub(super) struct Flag(pub(super) bool);
impl<'de> Deserialize<'de> for Flag {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v {
            Value::Bool(b) => Ok(Flag(*b)),
            v => Err(format!("expected true or false, got {}", kind(v))),
        })
    }
}

/// A backend option's value: a string, number or boolean, kept as text.
pub(super) struct OptValue(pub(super) String);
impl<'de> Deserialize<'de> for OptValue {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v {
            Value::String(s) => Ok(OptValue(s.clone())),
            Value::Number(n) => Ok(OptValue(n.to_string())),
            Value::Bool(b) => Ok(OptValue(b.to_string())),
            v => Err(format!("expected a string or number, got {}", kind(v))),
        })
    }
}

/// One integer >= `MIN` of a list.
pub(super) struct IntAtLeast<const MIN: u64>(pub(super) u64);
impl<'de, const MIN: u64> Deserialize<'de> for IntAtLeast<MIN> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        leaf(d, |v| match v.as_u64() {
            Some(n) if n >= MIN => Ok(IntAtLeast(n)),
            _ => Err(format!("expected an integer >= {MIN}, got {v}")),
        })
    }
}

/// A non-empty list of integers >= `MIN`, or a single one (a list of one).
pub(super) struct Ints<const MIN: u64>(pub(super) Vec<u64>);
impl<'de, const MIN: u64> Deserialize<'de> for Ints<MIN> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<const M: u64>;
        impl<'de, const M: u64> Visitor<'de> for V<M> {
            type Value = Ints<M>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "an integer >= {M} or a list of them")
            }
            fn visit_u64<E: de::Error>(self, n: u64) -> Result<Ints<M>, E> {
                if n >= M {
                    Ok(Ints(vec![n]))
                } else {
                    Err(E::custom(format!("expected an integer >= {M}, got {n}")))
                }
            }
            fn visit_i64<E: de::Error>(self, n: i64) -> Result<Ints<M>, E> {
                match u64::try_from(n) {
                    Ok(n) => self.visit_u64(n),
                    Err(_) => Err(E::custom(format!("expected an integer >= {M}, got {n}"))),
                }
            }
            fn visit_f64<E: de::Error>(self, x: f64) -> Result<Ints<M>, E> {
                Err(E::custom(format!("expected an integer >= {M}, got {x}")))
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Ints<M>, E> {
                Err(E::custom(format!(
                    "expected an integer >= {M}, got {}",
                    Value::String(s.into())
                )))
            }
            fn visit_bool<E: de::Error>(self, b: bool) -> Result<Ints<M>, E> {
                Err(E::custom(format!("expected an integer >= {M}, got {b}")))
            }
            fn visit_map<A: de::MapAccess<'de>>(self, _: A) -> Result<Ints<M>, A::Error> {
                Err(de::Error::custom(format!(
                    "expected an integer >= {M}, got an object"
                )))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Ints<M>, A::Error> {
                let mut out = Vec::new();
                while let Some(IntAtLeast(n)) = seq.next_element::<IntAtLeast<M>>()? {
                    out.push(n);
                }
                if out.is_empty() {
                    return Err(de::Error::custom("must not be an empty list"));
                }
                Ok(Ints(out))
            }
        }
        d.deserialize_any(V::<MIN>)
    }
}

// ---------------------------------------------------------------------------
// The raw spec, as written.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpec {
    pub(super) name: Option<Text>,
    #[allow(dead_code)]
    pub(super) description: Option<IgnoredAny>,
    pub(super) backends: Option<Value>,
    pub(super) settings: Option<RawSettings>,
    pub(super) report: Option<RawReport>,
    pub(super) generated: Option<Vec<RawFamily>>,
    pub(super) scenarios: Option<Vec<RawScenario>>,
    pub(super) simulate: Option<super::super::montecarlo::RawSim>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSettings {
    pub(super) time_limit_s: Option<Positive>,
    pub(super) max_iter: Option<Count>,
    pub(super) multiresolution: Option<Flag>,
    pub(super) refine: Option<Flag>,
    pub(super) tol: Option<Positive>,
    pub(super) options: Option<BTreeMap<String, BTreeMap<String, OptValue>>>,
    pub(super) repeats: Option<Count>,
    pub(super) mode: Option<Mode>,
    pub(super) budget: Option<RawBudget>,
    pub(super) sweep: Option<Count>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReport {
    pub(super) objective_rtol: Option<NonNegative>,
    pub(super) sgm_shift_s: Option<NonNegative>,
    pub(super) profile_shift_s: Option<NonNegative>,
    pub(super) max_evaluations: Option<RawBudget>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBudget {
    pub(super) objective: Option<Count>,
    pub(super) gradient: Option<Count>,
    pub(super) constraints: Option<Count>,
    pub(super) jacobian: Option<Count>,
    pub(super) hessian: Option<Count>,
}

impl RawBudget {
    pub(super) fn budget(self) -> EvalBudget {
        EvalBudget {
            objective: self.objective.map(|c| c.0),
            gradient: self.gradient.map(|c| c.0),
            constraints: self.constraints.map(|c| c.0),
            jacobian: self.jacobian.map(|c| c.0),
            hessian: self.hessian.map(|c| c.0),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFamily {
    pub(super) name: Option<Text>,
    pub(super) vehicles: Option<Ints<1>>,
    pub(super) seeds: Option<Ints<0>>,
    pub(super) collocation: Option<Ints<1>>,
    pub(super) control_points: Option<Ints<4>>,
    pub(super) layout: Option<Layout>,
    pub(super) arrival: Option<Arrival>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) path: Option<Text>,
    pub(super) name: Option<Text>,
    pub(super) collocation: Option<Ints<1>>,
    pub(super) control_points: Option<Ints<4>>,
}
