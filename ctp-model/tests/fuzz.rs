//! Bounded fuzzing of the two file readers with mutated inputs: the scenario
//! loader (`Scenario::from_json_str`, which validates) and the solution
//! reader (`SolutionFile::from_json_str` + `validate_against` + the splines
//! on the file's knots). Never a panic; every rejected input is a clean
//! error with a message; every accepted input is usable (the helpers the
//! pipeline calls on a valid scenario, and spline evaluation, do not panic).

use ctp_model::scenario::Scenario;
use ctp_model::solution::SolutionFile;
use ctp_model::Mission;
use proptest::prelude::*;
use serde_json::{json, Value};

const SCENARIO1: &str = include_str!("../../scenarios/scenario1.json");
const SCENARIO2: &str = include_str!("../../scenarios/scenario2.json");
const SOLUTION: &str = include_str!("../../tests/bad_inputs/base_solution.json");

/// Replacement values: edge numbers, wrong types, names that exist.
fn values() -> Vec<Value> {
    vec![
        json!(0),
        json!(-0.0),
        json!(-1),
        json!(1e-300),
        json!(1e300),
        json!(f64::MAX),
        json!(5e-324),
        json!(1u64 << 40),
        json!(u64::MAX),
        json!(i64::MIN),
        json!(0.5),
        json!(3),
        json!(6),
        json!(90),
        json!(-90),
        json!(1e6),
        json!(-1e6),
        json!(100000),
        json!(""),
        json!("x"),
        json!("UCAV1"),
        json!("T1"),
        json!("sequence"),
        Value::Null,
        json!(true),
        json!([]),
        json!([0, 0]),
        json!([1, 2, 3]),
        json!([0, 0, 0, 0, 1, 1, 1, 1]),
        json!({}),
    ]
}

/// Every path of a JSON value (keys and indices), containers included.
fn paths(v: &Value, prefix: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                prefix.push(json!(k));
                paths(c, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                prefix.push(json!(i));
                paths(c, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    let mut cur = v;
    for p in path {
        cur = match p {
            Value::String(k) => &mut cur[k.as_str()],
            Value::Number(i) => &mut cur[i.as_u64().unwrap() as usize],
            _ => unreachable!(),
        };
    }
    cur
}

/// Apply one mutation: 0 replace, 1 delete, 2 duplicate / add a key,
/// 3 scale a number.
fn mutate(v: &mut Value, sel: u32, op: u8, val: usize) {
    let mut all = Vec::new();
    paths(v, &mut Vec::new(), &mut all);
    let path = &all[sel as usize % all.len()];
    let vals = values();
    match op % 4 {
        0 => *at(v, path) = vals[val % vals.len()].clone(),
        1 | 2 if !path.is_empty() => {
            let (last, parent) = path.split_last().unwrap();
            let parent = at(v, parent);
            match (parent, last) {
                (Value::Object(m), Value::String(k)) => {
                    if op % 4 == 1 {
                        m.remove(k);
                    } else {
                        m.insert(format!("{k}_extra"), vals[val % vals.len()].clone());
                    }
                }
                (Value::Array(a), Value::Number(i)) => {
                    let i = i.as_u64().unwrap() as usize;
                    if op % 4 == 1 {
                        a.remove(i);
                    } else {
                        let c = a[i].clone();
                        a.insert(i, c);
                    }
                }
                _ => {}
            }
        }
        _ => {
            let t = at(v, path);
            if let Some(x) = t.as_f64() {
                let f = [1e-9, -1.0, 1e9, 1.0 + 1e-12, 0.0][val % 5];
                *t = json!(x * f);
            }
        }
    }
}

/// Byte-level damage to the text: truncate, delete, insert, or overwrite.
fn damage(text: &str, pos: usize, op: u8, byte: u8) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    let p = pos % (b.len() + 1);
    match op % 4 {
        0 => b.truncate(p),
        1 if p < b.len() => {
            b.remove(p);
        }
        2 => b.insert(p, byte),
        _ if p < b.len() => b[p] = byte,
        _ => {}
    }
    b
}

fn scenario_is_usable(s: &Scenario) {
    let m = Mission::from_scenario(s);
    for j in 0..s.vehicles.len() {
        let c = s.aar_center(j);
        assert!(c.iter().all(|x| x.is_finite()), "AAR centre {c:?}");
        assert!(s.gamma(j).is_finite() && s.gamma(j) > 0.0);
    }
    assert_eq!(m.vehicles.len(), s.vehicles.len());
    assert!(s.content_hash().starts_with("sha256:"));
    let again = Scenario::from_json_str(&s.to_json_string().unwrap()).unwrap();
    assert_eq!(&again, s);
}

fn check_scenario_text(text: &str) {
    match Scenario::from_json_str(text) {
        Ok(s) => scenario_is_usable(&s),
        Err(e) => assert!(!e.to_string().trim().is_empty()),
    }
}

fn check_solution_text(text: &str, scenario: &Scenario) {
    let sol = match SolutionFile::from_json_str(text) {
        Ok(s) => s,
        Err(e) => {
            assert!(!e.to_string().trim().is_empty());
            return;
        }
    };
    match sol.validate_against(scenario) {
        Ok(()) => {
            for v in &sol.vehicles {
                let sp = v.spline().expect("a validated vehicle has a spline");
                for i in 0..=50 {
                    let _ = sp.eval(i as f64 / 50.0);
                }
                let _ = sp.eval(-1.0);
                let _ = sp.eval(2.0);
                let _ = sp.eval(f64::NAN);
            }
        }
        Err(e) => assert!(!e.to_string().trim().is_empty()),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_scenarios_are_clean_errors_or_usable(
        second in any::<bool>(),
        muts in prop::collection::vec((any::<u32>(), any::<u8>(), any::<usize>()), 1..4),
    ) {
        let mut v: Value = serde_json::from_str(if second { SCENARIO2 } else { SCENARIO1 }).unwrap();
        for (sel, op, val) in muts {
            mutate(&mut v, sel, op, val);
        }
        check_scenario_text(&v.to_string());
    }

    #[test]
    fn damaged_scenario_text_is_a_clean_error(pos in any::<usize>(), op in any::<u8>(), byte in any::<u8>()) {
        let b = damage(SCENARIO1, pos, op, byte);
        if let Ok(text) = std::str::from_utf8(&b) {
            check_scenario_text(text);
        }
    }

    #[test]
    fn mutated_solutions_are_clean_errors_or_usable(
        muts in prop::collection::vec((any::<u32>(), any::<u8>(), any::<usize>()), 1..4),
    ) {
        let scenario = Scenario::from_json_str(SCENARIO1).unwrap();
        let mut v: Value = serde_json::from_str(SOLUTION).unwrap();
        for (sel, op, val) in muts {
            mutate(&mut v, sel, op, val);
        }
        check_solution_text(&v.to_string(), &scenario);
    }

    #[test]
    fn damaged_solution_text_is_a_clean_error(pos in any::<usize>(), op in any::<u8>(), byte in any::<u8>()) {
        let scenario = Scenario::from_json_str(SCENARIO1).unwrap();
        let b = damage(SOLUTION, pos, op, byte);
        if let Ok(text) = std::str::from_utf8(&b) {
            check_solution_text(text, &scenario);
        }
    }
}

#[test]
fn the_unmutated_inputs_are_accepted() {
    let s = Scenario::from_json_str(SCENARIO1).unwrap();
    scenario_is_usable(&s);
    scenario_is_usable(&Scenario::from_json_str(SCENARIO2).unwrap());
    let sol = SolutionFile::from_json_str(SOLUTION).unwrap();
    sol.validate_against(&s).unwrap();
    assert_eq!(sol.scenario_hash(), Some(s.content_hash().as_str()));
}

/// Pieces of expression text: symbols, numbers, operators, functions,
/// parentheses, commas, and a few bytes the lexer does not know.
const PIECES: [&str; 24] = [
    "v", "h", "mu", "a.x", "B", "2", "0.5", "1e-3", "+", "-", "*", "/", "^", "**", "(", ")",
    "sqrt(", "atan2(", "min(", ",", " ", "pi", "#", "1e999",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// The parser answers any text: a tree that prints as text parsing to
    /// the same tree, or a clean error with a message; never a panic.
    #[test]
    fn the_expression_parser_answers_any_text(picks in prop::collection::vec(0usize..PIECES.len(), 0..40)) {
        let text: String = picks.iter().map(|&i| PIECES[i]).collect();
        match ctp_model::expr::parse(&text) {
            Ok(ast) => {
                let printed = ast.to_string();
                let again = ctp_model::expr::parse(&printed)
                    .unwrap_or_else(|e| panic!("{text:?} printed as {printed:?}: {e}"));
                prop_assert_eq!(again.to_string(), printed);
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}

#[test]
fn an_expression_beyond_the_stated_limits_is_refused_naming_the_term() {
    use ctp_model::expr::{compile_spec, TermSpec, MAX_LEN, MAX_TOKENS};
    // a flat sum of 50 000 products (about 400 KB): refused, no overflow
    let big: Vec<String> = (0..50_000).map(|i| format!("{}.5*v", i % 10)).collect();
    let spec = TermSpec::path("huge", &big.join(" + "), Some(0.0), None, "m/s");
    let e = compile_spec(&spec, &["UCAV1"], 9.81)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("term 'huge'") && e.contains(&MAX_LEN.to_string()),
        "{e}"
    );
    // short text with too many tokens
    let many = vec!["v"; MAX_TOKENS / 2 + 10].join("+");
    assert!(many.len() < MAX_LEN);
    let spec = TermSpec::path("many", &many, Some(0.0), None, "m/s");
    let e = compile_spec(&spec, &["UCAV1"], 9.81)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("term 'many'") && e.contains(&MAX_TOKENS.to_string()),
        "{e}"
    );
    // at the token limit, on a thread with the default 2 MiB stack:
    // parsed, compiled, evaluated, printed and dropped (the deepest chain
    // a flat sum of symbols makes)
    std::thread::Builder::new()
        .stack_size(2 << 20)
        .spawn(|| {
            let text = vec!["v"; MAX_TOKENS.div_ceil(2)].join("+");
            let spec = TermSpec::path("wide", &text, Some(0.0), None, "m/s");
            let c = compile_spec(&spec, &["UCAV1"], 9.81).unwrap();
            let mut s = ctp_model::declare::VehicleAt::nan(0.5);
            s.v = 2.0;
            assert_eq!(c.expr.eval(&s), 2.0 * (MAX_TOKENS.div_ceil(2)) as f64);
            let ast = ctp_model::expr::parse(&text).unwrap();
            let printed = ast.to_string();
            assert_eq!(
                ctp_model::expr::parse(&printed).unwrap().to_string(),
                printed
            );
        })
        .unwrap()
        .join()
        .unwrap();
}
