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

// ---------------------------------------------------------------------------
// The expression parser (`ctp_model::expr`)

/// Pieces of expression text: symbols, numbers, operators, functions,
/// parentheses, commas, and a few bytes the lexer does not know.
const PIECES: [&str; 30] = [
    "v", "h", "mu", "a.x", "B", "2", "0.5", "1e-3", "+", "-", "*", "/", "^", "**", "(", ")",
    "sqrt(", "atan2(", "min(", ",", " ", "pi", "#", "1e999", "x", "n_h", "g", "é", ".", "1e",
];

/// A well-formed expression, generated: its text and a reference value.
#[derive(Clone, Debug)]
enum Gen {
    Num(f64),
    /// One of [`SYMS`].
    Sym(usize),
    Neg(Box<Gen>),
    /// A chain: a sum (`+ -`) or a product (`* /`); `true` marks the second
    /// operator (`-`, `/`) of each further operand.
    Chain(bool, Box<Gen>, Vec<(bool, Gen)>),
    /// An integer power.
    Pow(Box<Gen>, i32),
    /// One of [`FUNS`].
    Call(usize, Box<Gen>),
}

/// Symbols of the generated expressions and their values.
const SYMS: [(&str, f64); 5] = [("x", 1.25), ("y", 0.75), ("h", 1.5), ("v", 0.9), ("t", 1.1)];
/// Functions of the generated expressions.
const FUNS: [&str; 6] = ["sin", "cos", "tanh", "atan", "exp", "sqrt"];

fn gen_expr() -> impl Strategy<Value = Gen> {
    let leaf = prop_oneof![
        (0.25f64..4.0).prop_map(Gen::Num),
        (0..SYMS.len()).prop_map(Gen::Sym),
    ];
    leaf.prop_recursive(6, 96, 8, |inner| {
        prop_oneof![
            inner.clone().prop_map(|g| Gen::Neg(Box::new(g))),
            (
                any::<bool>(),
                inner.clone(),
                prop::collection::vec((any::<bool>(), inner.clone()), 1..8)
            )
                .prop_map(|(sum, first, rest)| Gen::Chain(sum, Box::new(first), rest)),
            (inner.clone(), 0..4i32).prop_map(|(g, k)| Gen::Pow(Box::new(g), k)),
            (0..FUNS.len(), inner).prop_map(|(f, g)| Gen::Call(f, Box::new(g))),
        ]
    })
}

impl Gen {
    /// The text, every composite operand in parentheses.
    fn text(&self) -> String {
        match self {
            Gen::Num(v) => format!("{v:?}"),
            Gen::Sym(i) => SYMS[*i].0.to_string(),
            Gen::Neg(x) => format!("-({})", x.text()),
            Gen::Chain(sum, first, rest) => {
                let mut s = format!("({}", first.text());
                for (second, t) in rest {
                    let op = match (sum, second) {
                        (true, false) => " + ",
                        (true, true) => " - ",
                        (false, false) => "*",
                        (false, true) => "/",
                    };
                    s.push_str(op);
                    s.push_str(&t.text());
                }
                s + ")"
            }
            Gen::Pow(x, k) => format!("({})^{k}", x.text()),
            Gen::Call(f, x) => format!("{}({})", FUNS[*f], x.text()),
        }
    }
    /// Reference value by plain recursion over `f64` (left to right; a
    /// constant divided by a variable is `recip(x) * c`, as the language
    /// specifies), and whether the subtree is constant.
    fn reference(&self) -> (f64, bool) {
        match self {
            Gen::Num(v) => (*v, true),
            Gen::Sym(i) => (SYMS[*i].1, false),
            Gen::Neg(x) => {
                let (v, c) = x.reference();
                (-v, c)
            }
            Gen::Chain(sum, first, rest) => {
                let (mut acc, mut konst) = first.reference();
                for (second, t) in rest {
                    let (v, c) = t.reference();
                    acc = match (sum, second) {
                        (true, false) => acc + v,
                        (true, true) => acc - v,
                        (false, false) => acc * v,
                        (false, true) if konst && !c => v.recip() * acc,
                        (false, true) => acc / v,
                    };
                    konst &= c;
                }
                (acc, konst)
            }
            Gen::Pow(x, k) => {
                let (v, c) = x.reference();
                (v.powi(*k), c)
            }
            Gen::Call(f, x) => {
                let (v, c) = x.reference();
                let r = match FUNS[*f] {
                    "sin" => v.sin(),
                    "cos" => v.cos(),
                    "tanh" => v.tanh(),
                    "atan" => v.atan(),
                    "exp" => v.exp(),
                    _ => v.sqrt(),
                };
                (r, c)
            }
        }
    }
}

/// The expression compiled for one aircraft and evaluated at [`SYMS`].
fn eval_text(text: &str) -> Result<f64, ctp_model::expr::ExprError> {
    let consts = std::collections::BTreeMap::new();
    let cx = ctp_model::expr::Context {
        pair: false,
        constants: &consts,
        g: 9.81,
    };
    let e = ctp_model::expr::Expr::new(text, &cx)?;
    let mut s = ctp_model::declare::VehicleAt::<f64>::nan(0.5);
    s.pos = [SYMS[0].1, SYMS[1].1, SYMS[2].1];
    s.v = SYMS[3].1;
    s.t = SYMS[4].1;
    Ok(e.eval(&s))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// The parser answers any text: a tree that prints as text parsing to
    /// the same tree, or a clean error with a message; never a panic. What
    /// parses also compiles and evaluates, or says why not.
    #[test]
    fn the_expression_parser_answers_any_text(picks in prop::collection::vec(0usize..PIECES.len(), 0..60)) {
        let text: String = picks.iter().map(|&i| PIECES[i]).collect();
        match ctp_model::expr::parse(&text) {
            Ok(ast) => {
                let printed = ast.to_string();
                let again = ctp_model::expr::parse(&printed)
                    .unwrap_or_else(|e| panic!("{text:?} printed as {printed:?}: {e}"));
                prop_assert_eq!(again.to_string(), printed);
                if let Err(e) = eval_text(&text) {
                    prop_assert!(!e.to_string().is_empty());
                }
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    /// A well-formed expression parses, prints back to the same tree, and
    /// evaluates to the bits of a plain recursive evaluation.
    #[test]
    fn well_formed_expressions_evaluate_as_the_reference(g in gen_expr()) {
        let text = g.text();
        let ast = ctp_model::expr::parse(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
        let printed = ast.to_string();
        prop_assert_eq!(ctp_model::expr::parse(&printed).unwrap().to_string(), printed.clone());
        let got = eval_text(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
        let (want, _) = g.reference();
        prop_assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "{text}: {got:e} != reference {want:e}"
        );
        prop_assert_eq!(eval_text(&printed).unwrap().to_bits(), got.to_bits());
    }
}

/// Terms of a flat sum of `n` products, `0.5*v + 1.5*v + ...`.
fn flat_sum(n: usize) -> String {
    let terms: Vec<String> = (0..n).map(|i| format!("{}.5*v", i % 10)).collect();
    terms.join(" + ")
}

/// On a thread with the default 2 MiB stack of a spawned Rust thread.
fn on_small_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(2 << 20)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn a_flat_sum_of_50_000_products_is_answered() {
    use ctp_model::expr::{compile_spec, parse, TermSpec};
    on_small_stack(|| {
        let text = flat_sum(50_000);
        assert!(text.len() > 390_000, "about 400 KB: {}", text.len());
        let spec = TermSpec::path("huge", &text, Some(0.0), None, "m/s");
        let c = compile_spec(&spec, &["UCAV1"], 9.81).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            c.expr.stack_depth(),
            2,
            "a flat sum holds two values at once"
        );
        let mut s = ctp_model::declare::VehicleAt::<f64>::nan(0.5);
        s.v = 2.0;
        // the same operations in the same order: the same bits
        let mut want = 2.0 * 0.5;
        for i in 1..50_000 {
            want += 2.0 * ((i % 10) as f64 + 0.5);
        }
        assert_eq!(c.expr.eval(&s).to_bits(), want.to_bits());
        let ast = parse(&text).unwrap();
        let printed = ast.to_string();
        assert_eq!(printed, text);
        drop(ast);
        drop(c);
    });
}

#[test]
fn expressions_beyond_the_stated_limits_are_refused_naming_the_term_and_the_limit() {
    use ctp_model::expr::{compile_spec, TermSpec, MAX_DEPTH, MAX_LEN, MAX_NODES};
    let refused = |name: &str, text: &str, limit: usize| {
        let spec = TermSpec::path(name, text, Some(0.0), None, "m/s");
        let e = compile_spec(&spec, &["UCAV1"], 9.81)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("term '{name}'")) && e.contains(&format!("the limit is {limit}")),
            "{e}"
        );
    };
    // longer than MAX_LEN bytes
    refused("long", &flat_sum(MAX_LEN / 8 + 1000), MAX_LEN);
    // more nodes than MAX_NODES in fewer bytes
    let many = vec!["v"; MAX_NODES / 2 + 10].join("+");
    assert!(many.len() < MAX_LEN);
    refused("many", &many, MAX_NODES);
    // nested deeper than MAX_DEPTH
    let deep = format!(
        "{}v{}",
        "(".repeat(MAX_DEPTH + 1),
        ")".repeat(MAX_DEPTH + 1)
    );
    refused("deep", &deep, MAX_DEPTH);
    let deep = format!("{}v", "-".repeat(MAX_DEPTH + 1));
    refused("minus", &deep, MAX_DEPTH);
    // at the limits: answered
    on_small_stack(|| {
        let ok = format!("{}v{}", "(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH));
        let spec = TermSpec::path("nested", &ok, Some(0.0), None, "m/s");
        compile_spec(&spec, &["UCAV1"], 9.81).unwrap();
        let ok = (0..MAX_DEPTH - 1).fold("v".to_string(), |s, _| format!("v*({s} + 1)"));
        let spec = TermSpec::path("nested", &ok, Some(0.0), None, "m/s");
        let c = compile_spec(&spec, &["UCAV1"], 9.81).unwrap();
        assert!(c.expr.stack_depth() > ctp_model::expr::INLINE_STACK);
        let mut s = ctp_model::declare::VehicleAt::<f64>::nan(0.5);
        s.v = 0.5;
        assert!(c.expr.eval(&s).is_finite());
    });
}

#[test]
fn deep_trees_built_in_code_print_and_drop_on_a_small_stack() {
    use ctp_model::expr::{parse, Ast, AstNode, BinOp};
    on_small_stack(|| {
        // a chain of binary nodes 100 000 deep (not flattened): printed as
        // a flat sum, which parses into one n-ary node
        let mut t = Ast::sym("v");
        for _ in 0..100_000 {
            t = Ast::new(AstNode::Bin(
                BinOp::Add,
                Box::new(t),
                Box::new(Ast::num(1.0)),
            ));
        }
        let text = t.to_string();
        assert!(text.starts_with("v + 1 + 1"));
        let flat = parse(&text).unwrap();
        assert!(matches!(&flat.node, AstNode::Sum(_, rest) if rest.len() == 100_000));
        drop(t);
        // 100 000 nested minus signs: printed, refused by depth, dropped
        let mut n = Ast::sym("v");
        for _ in 0..100_000 {
            n = n.negated();
        }
        let e = parse(&n.to_string()).unwrap_err().to_string();
        assert!(e.contains("nested deeper"), "{e}");
        drop(n);
    });
}
