//! Expression terms (`ctp_model::expr`): parsing, errors, exact derivatives
//! against central differences, bit-for-bit equality with the same terms
//! written in Rust, scenario files with `terms`, no allocation.
//!
//! Longer than 800 lines: the parser, the derivative checks and the Rust twins of the terms share this binary's set-up (each binary costs CI a link).

use ctp_autodiff::check::check_term;
use ctp_autodiff::{Kernel, Out, Scalar};
use ctp_model::bspline::Knots;
use ctp_model::declare::{
    pair_term, vehicle_term, DynPairTerm, DynVehicleTerm, Kind, Motion, PairPlace, PairTerm, Row,
    VehicleAt, VehicleTerm, Velocity,
};
use ctp_model::expr::*;
use ctp_model::scenario::Scenario;
use ctp_model::Mission;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::Arc;

// ---------------------------------------------------------------------------
// Allocation counting (per thread: tests run in parallel).

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}
struct Counting;
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}
#[global_allocator]
static A: Counting = Counting;
fn allocs() -> usize {
    ALLOCS.with(|c| c.get())
}

// ---------------------------------------------------------------------------
// Helpers

fn mission() -> Mission {
    let path = format!("{}/../scenarios/scenario1.json", env!("CARGO_MANIFEST_DIR"));
    Mission::from_scenario(&Scenario::load(path).unwrap())
}

fn scenario_text() -> String {
    let path = format!("{}/../scenarios/scenario1.json", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(path).unwrap()
}

fn spec(name: &str, kind: TermKind, expr: &str) -> TermSpec {
    TermSpec {
        name: name.into(),
        kind,
        expr: expr.into(),
        lower: None,
        upper: None,
        units: String::new(),
        weight: None,
        vehicles: None,
        constants: BTreeMap::new(),
    }
}

fn constraint(name: &str, expr: &str, lower: f64, units: &str) -> TermSpec {
    TermSpec {
        lower: Some(lower),
        units: units.into(),
        ..spec(name, TermKind::Path, expr)
    }
}

fn vehicle(h: TermHandle) -> Arc<dyn DynVehicleTerm> {
    match h {
        TermHandle::Vehicle(t) => t,
        TermHandle::Pair(_) => panic!("expected a vehicle term"),
    }
}

fn pair(h: TermHandle) -> Arc<dyn DynPairTerm> {
    match h {
        TermHandle::Pair(t) => t,
        TermHandle::Vehicle(_) => panic!("expected a pairwise term"),
    }
}

fn declare1(s: &TermSpec) -> TermHandle {
    declare(s, &mission()).unwrap_or_else(|e| panic!("{e}"))
}

/// Error message of a spec that must fail.
fn err(s: &TermSpec) -> String {
    match declare(s, &mission()) {
        Ok(_) => panic!("{} should fail", s.expr),
        Err(e) => e.to_string(),
    }
}

/// f64 value of a vehicle expression at a state with the given fields.
fn value(text: &str, set: &[(&str, f64)]) -> f64 {
    let consts = BTreeMap::new();
    let cx = Context {
        pair: false,
        constants: &consts,
        g: 9.81,
    };
    let e = Expr::new(text, &cx).unwrap_or_else(|e| panic!("{e}"));
    let mut s = VehicleAt::<f64>::nan(0.5);
    for (k, v) in set {
        let f = VEHICLE_SYMBOLS.iter().find(|s| s.0 == *k).unwrap().1;
        match f {
            Field::X => s.pos[0] = *v,
            Field::Y => s.pos[1] = *v,
            Field::H => s.pos[2] = *v,
            Field::V => s.v = *v,
            Field::Time => s.t = *v,
            _ => unreachable!(),
        }
    }
    e.eval(&s)
}

/// A curved flight: 8 control points (km), T (100 s), ~200 m/s.
fn flat_point() -> [f64; 13] {
    let mut x = [0.0; 13];
    for i in 0..4 {
        let fi = i as f64 + 2.0;
        x[3 * i] = 3.0 * fi + 0.4 * (0.9 * fi).sin();
        x[3 * i + 1] = 1.0 + 0.8 * (0.7 * fi).cos() + 0.3 * fi;
        x[3 * i + 2] = 2.0 + 0.15 * fi + 0.05 * fi * fi;
    }
    x[12] = 1.3;
    x
}

/// Node variables: x, y, h (km), v (100 m/s), gamma, psi (rad), A, n_x,
/// B (g), T (100 s).
fn node_point() -> [f64; 10] {
    [4.0, 3.0, 2.5, 2.1, 0.05, 0.7, 0.9, 0.15, 0.3, 1.4]
}

/// Worst relative error of the kernel's Jacobian and Hessian against
/// central differences (`ctp_autodiff::check::check_term`: each entry
/// judged at its best step of a sweep); every entry must be finite.
fn fd_check(k: &dyn Kernel, x: &[f64]) -> (f64, f64) {
    let w: Vec<f64> = (0..k.outputs()).map(|i| 0.7 + 0.3 * i as f64).collect();
    let rep = check_term(k, x, &w);
    assert!(!rep.non_finite, "non-finite value or derivative: {rep:?}");
    (rep.jacobian, rep.hessian)
}

fn flat_kernel(t: &Arc<dyn DynVehicleTerm>, tau: f64) -> Box<dyn Kernel> {
    let basis = Knots::new(8).basis_at(tau);
    // the point's four control points are variables 0..12 whatever the span
    t.flat_kernel(0, basis, tau, 9.81, 1.0, std::array::from_fn(|i| i))
}

fn node_kernel(t: &Arc<dyn DynVehicleTerm>, tau: f64) -> Box<dyn Kernel> {
    t.node_kernel(0, tau, 9.81, 1.0, std::array::from_fn(|i| i))
}

/// Pair layout of `DynPairTerm::flat_kernel`: earlier vehicle's four control
/// points (0..12), T_e (12), six control points of the later one (13..31),
/// T_l (31).
fn pair_place() -> (PairPlace, [f64; 32]) {
    let knots = Knots::new(8);
    let frac = 0.4;
    let place = PairPlace {
        pair: (0, 1),
        j_early: true,
        early: knots.basis_at(frac),
        frac,
        late_knots: knots,
        late_first: 0,
    };
    let mut x = [0.0; 32];
    let f = flat_point();
    x[..12].copy_from_slice(&f[..12]);
    x[12] = 1.2;
    for i in 0..6 {
        let fi = i as f64;
        x[13 + 3 * i] = 2.0 * fi + 0.3;
        x[13 + 3 * i + 1] = 4.0 + 0.5 * fi - 0.1 * fi * fi;
        x[13 + 3 * i + 2] = 2.2 + 0.1 * fi;
    }
    x[31] = 1.5; // tau_late = 0.4 * 1.2 / 1.5 = 0.32, span 1 of the window
    (place, x)
}

// ---------------------------------------------------------------------------
// Parsing

#[test]
fn precedence_associativity_and_unary_minus() {
    let x3 = [("x", 3.0)];
    for (text, want) in [
        ("2^3^2", 512.0),
        ("2**3**2", 512.0),
        ("-2^2", -4.0),
        ("-x^2", -9.0),
        ("(-x)^2", 9.0),
        ("2^-1", 0.5),
        ("2*-3", -6.0),
        ("8/2/2", 2.0),
        ("2-3-4", -5.0),
        ("1+2*3", 7.0),
        ("(1+2)*3", 9.0),
        ("- - x", 3.0),
        ("+x", 3.0),
        ("x*x - 2*x + 1", 4.0),
        ("1e-3*x*1E3", 3.0 * 1e-3 * 1e3),
        (".5*x", 1.5),
        ("max(x, 2) + min(x, 2)", 5.0),
        ("abs(-x)", 3.0),
        ("sqrt(x^2 + 16)", 5.0),
        ("pi", std::f64::consts::PI),
        ("g", 9.81),
    ] {
        assert_eq!(value(text, &x3), want, "{text}");
    }
    assert!((value("atan2(1, 1)", &[]) - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    assert!((value("atan2(1, -1)", &[]) - 3.0 * std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    assert!((value("log(exp(2))", &[]) - 2.0).abs() < 1e-15);
}

fn strip(a: &Ast) -> Ast {
    Ast::new(match &a.node {
        AstNode::Num(v) => AstNode::Num(*v),
        AstNode::Sym(s) => AstNode::Sym(s.clone()),
        AstNode::Neg(x) => AstNode::Neg(Box::new(strip(x))),
        AstNode::Sum(first, rest) => AstNode::Sum(
            Box::new(strip(first)),
            rest.iter().map(|(op, t)| (*op, strip(t))).collect(),
        ),
        AstNode::Prod(first, rest) => AstNode::Prod(
            Box::new(strip(first)),
            rest.iter().map(|(op, t)| (*op, strip(t))).collect(),
        ),
        AstNode::Bin(op, l, r) => AstNode::Bin(*op, Box::new(strip(l)), Box::new(strip(r))),
        AstNode::Call(f, args) => AstNode::Call(f.clone(), args.iter().map(strip).collect()),
    })
}

#[test]
fn rendering_parses_back_to_the_same_tree() {
    for text in [
        "v - (150 + 0.02*h)",
        "a - (b - c)",
        "(a - b) - c",
        "a/(b*c)",
        "a/b*c",
        "(a^b)^c",
        "a^b^c",
        "-a^2",
        "(-a)^2",
        "a*-b",
        "a - -b",
        "-(a + b)",
        "atan2(vy, vx) + max(v, 1e-9)*1e300",
        "(a.x - b.x)^2 + (a.y - b.y)^2",
        "0.1 + 0.2",
        "2^-x",
    ] {
        let a = parse(text).unwrap();
        let rendered = a.to_string();
        let b = parse(&rendered).unwrap_or_else(|e| panic!("{rendered}: {e}"));
        assert_eq!(strip(&a), strip(&b), "{text} -> {rendered}");
    }
    assert_eq!(
        parse("v - (150 + 0.02*h)").unwrap().to_string(),
        "v - (150 + 0.02*h)"
    );
    // trees built in code (as the Python module does) render minimally
    let t = Ast::sym("v").bin(
        BinOp::Sub,
        Ast::num(150.0).bin(BinOp::Add, Ast::num(0.02).bin(BinOp::Mul, Ast::sym("h"))),
    );
    assert_eq!(t.to_string(), "v - (150 + 0.02*h)");
    assert_eq!(
        Ast::num(-3.0).bin(BinOp::Pow, Ast::sym("x")).to_string(),
        "(-3)^x"
    );
    assert_eq!(
        Ast::sym("x").bin(BinOp::Sub, Ast::num(-3.0)).to_string(),
        "x - -3"
    );
    assert_eq!(Ast::num(0.1 + 0.2).to_string(), "0.30000000000000004");
}

// ---------------------------------------------------------------------------
// Errors

#[test]
fn unknown_symbol_names_term_position_and_known_symbols() {
    let e = err(&constraint("speed_floor", "vv - 150", 0.0, "m/s"));
    assert_eq!(
        e,
        "term 'speed_floor': unknown symbol 'vv' at 0..2; known: t, T, x, y, h, vx, vy, vh, v, \
         gamma, psi, mu, n_x, n_h, ax, ay, ah, A, B, pi, g"
    );
    let mut s = constraint("c", "v - (150 + k*hh)", 0.0, "m/s");
    s.constants.insert("k".into(), 0.02);
    let e = err(&s);
    assert!(
        e.starts_with("term 'c': unknown symbol 'hh' at 13..15; known: t, T,"),
        "{e}"
    );
    assert!(e.ends_with("A, B, pi, g, k"), "{e}");
    // pair symbols are not vehicle symbols and vice versa
    let e = err(&constraint("c", "a.x - 1", 0.0, "m"));
    assert!(e.contains("unknown symbol 'a.x' at 0..3"), "{e}");
    let mut p = spec("sep", TermKind::Pairwise, "a.x - b.v");
    p.lower = Some(0.0);
    let e = err(&p);
    assert!(
        e.starts_with("term 'sep': unknown symbol 'b.v' at 6..9; known: t, a.t, a.T, a.x"),
        "{e}"
    );
}

#[test]
fn syntax_errors_carry_byte_positions() {
    for (text, want) in [
        (
            "v - (150 + 0.02*h",
            "expected ')', found end of expression at 17..17",
        ),
        (
            "2 +* v",
            "expected a number, a symbol, a function or '(', found '*' at 3..4",
        ),
        ("v $ 2", "unexpected character '$' at 2..3"),
        ("v v", "unexpected 'v' after a complete expression at 2..3"),
        ("1.2.3", "invalid number '1.2.3' at 0..5"),
        ("", "empty expression at 0..0"),
        ("   ", "empty expression at 0..3"),
        (
            "sqrt(v",
            "expected ',' or ')', found end of expression at 6..6",
        ),
        (
            "sqr(v)",
            "unknown function 'sqr' at 0..3; known: sqrt, exp, log",
        ),
        ("1 + atan2(v)", "'atan2' takes 2 arguments, got 1 at 4..12"),
        ("sqrt(v, h)", "'sqrt' takes 1 argument, got 2 at 0..10"),
        ("v + 1e999", "invalid number '1e999' at 4..9"),
    ] {
        let e = err(&constraint("c", text, 0.0, ""));
        assert!(e.starts_with(&format!("term 'c': {want}")), "{text}: {e}");
    }
    let deep = format!("{}v{}", "(".repeat(300), ")".repeat(300));
    let e = err(&constraint("c", &deep, 0.0, ""));
    assert!(e.contains("nested deeper than 200 levels"), "{e}");
}

#[test]
fn spec_rules() {
    let cases: Vec<(TermSpec, &str)> = vec![
        (
            constraint("c", "v", 0.0, "km/h"),
            "term 'c': unknown units 'km/h'; known: '', 'm', 'm/s', 's', 'rad', 'g'",
        ),
        (
            spec("c", TermKind::Path, "v"),
            "term 'c': a constraint needs a lower or an upper bound",
        ),
        (
            TermSpec {
                upper: Some(1.0),
                ..constraint("c", "v", 2.0, "")
            },
            "term 'c': lower 2 > upper 1",
        ),
        (
            TermSpec {
                weight: Some(1.0),
                ..constraint("c", "v", 2.0, "")
            },
            "term 'c': weight applies to costs, not to a path constraint",
        ),
        (
            TermSpec {
                lower: Some(0.0),
                ..spec("load", TermKind::RunningCost, "n_h^2")
            },
            "term 'load': a running_cost has no lower or upper bound",
        ),
        (
            TermSpec {
                units: "g".into(),
                ..spec("load", TermKind::TerminalCost, "n_h^2")
            },
            "term 'load': units apply to constraints, not to a terminal_cost",
        ),
        (
            TermSpec {
                vehicles: Some(vec!["UCAV9".into()]),
                ..constraint("c", "v", 0.0, "")
            },
            "term 'c': vehicles: 'UCAV9' is not a vehicle (known: UCAV1, UCAV2)",
        ),
        (
            constraint("bad name", "v", 0.0, ""),
            "term 'bad name': name \"bad name\"",
        ),
        (
            constraint("c", "2*pi + k", 0.0, ""),
            "term 'c': unknown symbol 'k'",
        ),
        (
            constraint("envelope", "v", 0.0, ""),
            "term 'envelope': name 'envelope' is a built-in term's (reserved: area,",
        ),
        (
            spec("late", TermKind::DurationCost, "T + h"),
            "term 'late': a duration_cost reads the duration T only",
        ),
        (
            TermSpec {
                constants: [("k".to_string(), 1.0)].into(),
                ..constraint("c", "2*pi + k", 0.0, "")
            },
            "term 'c': the expression reads no state symbol (it is the constant 7.28",
        ),
        (
            TermSpec {
                constants: [("v".to_string(), 1.0)].into(),
                ..constraint("c", "v", 0.0, "")
            },
            "term 'c': constants: 'v' is a symbol or function",
        ),
        (
            TermSpec {
                weight: Some(f64::NAN),
                ..spec("load", TermKind::RunningCost, "n_h^2")
            },
            "term 'load': weight: NaN is not finite",
        ),
    ];
    for (s, want) in cases {
        let e = err(&s);
        assert!(e.starts_with(want), "{e}\n  wanted: {want}");
    }
    // duplicate names: validate_specs reports the second
    let specs = vec![constraint("c", "v", 0.0, ""), constraint("c", "h", 0.0, "")];
    let errs = validate_specs(&specs, &["UCAV1"], 9.81);
    assert_eq!(errs.len(), 1);
    assert_eq!(errs[0].0, 1);
    assert_eq!(
        errs[0].1.to_string(),
        "term 'c': duplicate name (first at terms[0])"
    );
}

// ---------------------------------------------------------------------------
// Scenario files

fn with_terms(terms: &str) -> String {
    let text = scenario_text();
    let i = text.rfind('}').unwrap();
    format!("{},\n\"terms\": {terms}\n}}", &text[..i].trim_end())
}

#[test]
fn scenario_terms_parse_validate_and_round_trip() {
    let text = with_terms(
        r#"[{"name": "speed_floor", "kind": "path", "expr": "v - (150 + 0.02*h)", "lower": 0, "units": "m/s"},
            {"name": "load", "kind": "running_cost", "expr": "n_h^2", "weight": 0.01},
            {"name": "sep", "kind": "pairwise", "expr": "(a.x - b.x)^2 + (a.y - b.y)^2 - d^2",
             "lower": 0, "units": "m^2", "constants": {"d": 1500}, "vehicles": ["UCAV1", "UCAV2"]}]"#,
    );
    let sc = Scenario::from_json_str(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sc.terms.len(), 3);
    assert_eq!(sc.terms[0].kind, TermKind::Path);
    assert_eq!(sc.terms[2].constants["d"], 1500.0);
    let back = Scenario::from_json_str(&sc.to_json_string().unwrap()).unwrap();
    assert_eq!(back, sc);
    // a scenario without terms writes none
    let plain = Scenario::from_json_str(&scenario_text()).unwrap();
    assert!(plain.terms.is_empty());
    assert!(!plain.to_json_string().unwrap().contains("\"terms\""));

    let set = term_set(&sc.terms, &Mission::from_scenario(&sc)).unwrap();
    assert_eq!(set.names(), ["speed_floor", "load", "sep"]);
    let late = vehicle(declare1(&spec("late", TermKind::DurationCost, "T/100")));
    assert_eq!(late.kind(), Kind::DurationCost);
    assert!(!late.inputs().position_h && !late.inputs().velocity && late.inputs().duration);
    assert_eq!(set.vehicle[0].kind(), Kind::Path);
    assert_eq!(set.vehicle[1].kind(), Kind::RunningCost);
    assert_eq!(
        set.vehicle[0].rows(0),
        [Row::at_least("speed_floor", 0.0).scale(100.0).unit("m/s")]
    );
    assert_eq!(
        set.pair[0].rows(0, 1),
        [Row::at_least("sep", 0.0).scale(1e6).unit("m^2")]
    );
    assert!(set.pair[0].applies(0, 1));
}

#[test]
fn scenario_validation_names_the_term() {
    let text =
        with_terms(r#"[{"name": "speed_floor", "kind": "path", "expr": "vv - 150", "lower": 0}]"#);
    let e = Scenario::from_json_str(&text).unwrap_err().to_string();
    assert!(
        e.starts_with("terms[0]: term 'speed_floor': unknown symbol 'vv' at 0..2; known: t, T,"),
        "{e}"
    );
    let sc = Scenario::from_json_str_unvalidated(&with_terms(
        r#"[{"name": "a", "kind": "path", "expr": "v +", "lower": 0},
            {"name": "b", "kind": "path", "expr": "v", "lower": 0, "units": "mph"}]"#,
    ))
    .unwrap();
    let errs: Vec<String> = sc
        .validation_errors()
        .iter()
        .map(|e| e.to_string())
        .collect();
    assert_eq!(errs.len(), 2, "{errs:?}");
    assert!(errs[0].starts_with("terms[0]: term 'a': expected a number"));
    assert!(errs[1].starts_with("terms[1]: term 'b': unknown units 'mph'"));
    // bad kind and unknown keys are schema errors with line and column
    let e = Scenario::from_json_str(&with_terms(
        r#"[{"name": "a", "kind": "paths", "expr": "v", "lower": 0}]"#,
    ))
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("unknown variant `paths`, expected one of `path`"),
        "{e}"
    );
    assert!(e.contains("line "), "{e}");
    let e = Scenario::from_json_str(&with_terms(
        r#"[{"name": "a", "kind": "path", "expr": "v", "lower": 0, "unit": "m/s"}]"#,
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("unknown field `unit`"), "{e}");
}

// ---------------------------------------------------------------------------
// Input sets

#[test]
fn the_input_set_follows_the_symbols() {
    for (text, class, inputs_velocity, inputs_xy) in [
        ("x^2 + y^2", InputClass::Position, false, true),
        ("h - 0.5*t", InputClass::PositionTime, false, true),
        ("h/T", InputClass::PositionTime, false, true),
        ("v - (150 + 0.02*h)", InputClass::Velocity, true, true),
        ("psi + vx", InputClass::Velocity, true, true),
        ("n_h^2", InputClass::Motion, true, false),
        ("A*h + B", InputClass::Motion, true, false),
        ("ax*x", InputClass::Full, true, true),
    ] {
        let consts = BTreeMap::new();
        let cx = Context {
            pair: false,
            constants: &consts,
            g: 9.81,
        };
        assert_eq!(Expr::new(text, &cx).unwrap().input_class(), class, "{text}");
        let t = vehicle(declare1(&constraint("c", text, 0.0, "")));
        assert_eq!(t.inputs().velocity, inputs_velocity, "{text}");
        assert_eq!(t.inputs().position_xy, inputs_xy, "{text}");
    }
}

// ---------------------------------------------------------------------------
// Derivatives against central differences

const RICH: &str = "sqrt(vx^2 + vy^2)*cos(gamma) + exp(-h/1000) + log(v) + atan2(vy, vx) \
                    + tan(gamma) + min(v, 1000) + max(n_x, -5) + abs(B - 7) + A^3 + mu \
                    + n_h^2 + ax*ay/(1 + ah^2) + t/T + x*y/1e6 + (v/100)^(h/2000) + v^1.5 \
                    + 3/v + 2^(t/100) - sin(psi)*asin(0.3) + atan(vh) + tanh(gamma) + psi";

#[test]
fn vehicle_terms_match_finite_differences() {
    let mut specs = vec![
        constraint("speed_floor", "v - (150 + 0.02*h)", 0.0, "m/s"),
        constraint("rich", RICH, 0.0, ""),
        constraint("pos", "(x - 9000)^2/1e6 + y*h/1e6", 0.0, "m^2"),
        constraint("time", "h - 10*t + T", 0.0, "m"),
        constraint("motion", "A*sin(0.5) - B*cos(0.5) + n_x*h/1000", 0.0, "g"),
        spec("load", TermKind::RunningCost, "n_h^2 + (v - 200)^2/1e4"),
        spec("end", TermKind::TerminalCost, "(h - 2000)^2/1e6 + T/100"),
        spec("late", TermKind::DurationCost, "(T/100)^2 + exp(t/200)"),
    ];
    specs[5].weight = Some(0.01);
    for s in &specs {
        let t = vehicle(declare1(s));
        for tau in [0.0, 0.37, 1.0] {
            let k = flat_kernel(&t, tau);
            let (ej, eh) = fd_check(&*k, &flat_point());
            assert!(
                ej < 1e-6 && eh < 1e-6,
                "{} flat tau={tau}: {ej:e} {eh:e}",
                s.name
            );
            let k = node_kernel(&t, tau);
            let (ej, eh) = fd_check(&*k, &node_point());
            assert!(
                ej < 1e-6 && eh < 1e-6,
                "{} node tau={tau}: {ej:e} {eh:e}",
                s.name
            );
        }
    }
}

/// A long flat chain of `+ -` whose operands are chains of `* /`, over
/// every kind of symbol (one n-ary node each after parsing).
fn long_chain(n: usize, syms: &[&str]) -> String {
    let mut s = String::new();
    for i in 0..n {
        let (a, b, c) = (
            syms[i % syms.len()],
            syms[(3 * i + 1) % syms.len()],
            syms[(7 * i + 2) % syms.len()],
        );
        let k = 0.5 + (i % 7) as f64 * 0.25;
        let op = if i == 0 {
            ""
        } else if i % 3 == 1 {
            " - "
        } else {
            " + "
        };
        s.push_str(&format!("{op}{k}*{a}*{b}/(3 + {c}^2)/{k}"));
    }
    s
}

#[test]
fn long_chains_match_finite_differences() {
    let syms = [
        "v/100", "h/1000", "gamma", "vx/100", "A", "B", "n_x", "x/1000", "y/1000", "t/T",
    ];
    let mut specs = vec![
        constraint("chain", &long_chain(300, &syms), 0.0, ""),
        spec("chain_cost", TermKind::RunningCost, &long_chain(120, &syms)),
    ];
    specs[1].weight = Some(0.5);
    for s in &specs {
        let t = vehicle(declare1(s));
        for tau in [0.0, 0.37, 1.0] {
            let k = flat_kernel(&t, tau);
            let (ej, eh) = fd_check(&*k, &flat_point());
            assert!(
                ej < 1e-6 && eh < 1e-6,
                "{} flat tau={tau}: {ej:e} {eh:e}",
                s.name
            );
            let k = node_kernel(&t, tau);
            let (ej, eh) = fd_check(&*k, &node_point());
            assert!(
                ej < 1e-6 && eh < 1e-6,
                "{} node tau={tau}: {ej:e} {eh:e}",
                s.name
            );
        }
    }
    let psyms = [
        "a.x/1000", "b.x/1000", "a.y/1000", "b.y/1000", "a.h/1000", "b.h/1000", "a.T/b.T", "t/100",
    ];
    let mut p = spec("chain_pair", TermKind::Pairwise, &long_chain(200, &psyms));
    p.lower = Some(0.0);
    let t = pair(declare1(&p));
    let (place, x) = pair_place();
    let k = t.flat_kernel(place, std::array::from_fn(|i| i));
    let (ej, eh) = fd_check(&*k, &x);
    assert!(ej < 1e-6 && eh < 1e-6, "{ej:e} {eh:e}");
}

#[test]
fn pair_terms_match_finite_differences() {
    let mut s = spec(
        "sep",
        TermKind::Pairwise,
        "((a.x - b.x)^2 + (a.y - b.y)^2 + (a.h - b.h)^2 - d^2)/(2*d) + 0.01*(a.t - b.t) + a.T/b.T + t/100",
    );
    s.lower = Some(0.0);
    s.units = "m".into();
    s.constants.insert("d".into(), 500.0);
    let t = pair(declare1(&s));
    let (place, x) = pair_place();
    let k = t.flat_kernel(place, std::array::from_fn(|i| i));
    let (ej, eh) = fd_check(&*k, &x);
    assert!(ej < 1e-6 && eh < 1e-6, "{ej:e} {eh:e}");
}

// ---------------------------------------------------------------------------
// The same terms written in Rust: bit-for-bit equal

struct SpeedFloor;
impl VehicleTerm for SpeedFloor {
    type Inputs = Velocity;
    fn name(&self) -> &str {
        "speed_floor"
    }
    fn kind(&self) -> Kind {
        Kind::Path
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::at_least("speed_floor", 0.0).scale(100.0).unit("m/s")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, s.v - (s.pos[2] * 0.02 + 150.0));
    }
}

struct Load;
impl VehicleTerm for Load {
    type Inputs = Motion;
    fn name(&self) -> &str {
        "load"
    }
    fn kind(&self) -> Kind {
        Kind::RunningCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("load")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, (s.a * s.a + s.b * s.b) * 0.01);
    }
}

struct Sep;
impl PairTerm for Sep {
    fn name(&self) -> &str {
        "sep"
    }
    fn rows(&self, _j: usize, _k: usize) -> Vec<Row> {
        vec![Row::at_least("sep", 0.0).scale(1e6).unit("m^2")]
    }
    fn eval<S: Scalar>(&self, a: &VehicleAt<S>, b: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let d: [S; 3] = std::array::from_fn(|c| a.pos[c] - b.pos[c]);
        out.set(0, d[0].powi(2) + d[1].powi(2) + d[2].powi(2) - 250000.0);
    }
}

/// Value, Jacobian and Hessian of two kernels are identical bits.
fn same_bits(a: &dyn Kernel, b: &dyn Kernel, x: &[f64]) {
    assert_eq!(a.vars(), b.vars());
    let (n, m) = (a.vars().len(), a.outputs());
    assert_eq!(m, b.outputs());
    let run = |k: &dyn Kernel| {
        let mut v = vec![0.0; m];
        k.value(x, &mut v);
        let mut v2 = vec![0.0; m];
        let mut j = vec![0.0; m * n];
        k.jacobian(x, &mut v2, &mut j);
        let mut h = vec![0.0; n * (n + 1) / 2];
        k.hessian_add(x, &vec![0.8; m], &mut h);
        let bits = |s: &[f64]| s.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        (bits(&v), bits(&v2), bits(&j), bits(&h))
    };
    let (ra, rb) = (run(a), run(b));
    assert_eq!(ra, rb);
    assert!(
        ra.2.iter().any(|&b| f64::from_bits(b) != 0.0),
        "Jacobian is zero"
    );
}

#[test]
fn expression_terms_equal_rust_terms_bit_for_bit() {
    let mut load = spec("load", TermKind::RunningCost, "n_h^2");
    load.weight = Some(0.01);
    for (e, r) in [
        (
            vehicle(declare1(&constraint(
                "speed_floor",
                "v - (150 + 0.02*h)",
                0.0,
                "m/s",
            ))),
            vehicle_term(SpeedFloor),
        ),
        (vehicle(declare1(&load)), vehicle_term(Load)),
    ] {
        assert_eq!(e.rows(0), r.rows(0));
        assert_eq!(e.kind(), r.kind());
        assert_eq!(e.inputs(), r.inputs());
        for tau in [0.0, 0.37, 1.0] {
            same_bits(
                &*flat_kernel(&e, tau),
                &*flat_kernel(&r, tau),
                &flat_point(),
            );
            same_bits(
                &*node_kernel(&e, tau),
                &*node_kernel(&r, tau),
                &node_point(),
            );
        }
        // the checker's path: f64 values at a full state
        let st = VehicleAt::from_node(
            &[4000.0, 3000.0, 2500.0, 210.0, 0.05, 0.7],
            &[0.9, 0.15, 0.3],
            140.0,
            0.4,
            9.81,
        );
        let (mut a, mut b) = (Vec::new(), Vec::new());
        e.values(0, &st, &mut a);
        r.values(0, &st, &mut b);
        assert_eq!(a, b);
        assert!(a[0].is_finite());
    }
    let mut s = spec(
        "sep",
        TermKind::Pairwise,
        "(a.x - b.x)^2 + (a.y - b.y)^2 + (a.h - b.h)^2 - 500^2",
    );
    s.lower = Some(0.0);
    s.units = "m^2".into();
    let (e, r) = (pair(declare1(&s)), pair_term(Sep));
    assert_eq!(e.rows(0, 1), r.rows(0, 1));
    let (place, x) = pair_place();
    let vars = std::array::from_fn(|i| i);
    same_bits(
        &*e.flat_kernel(place.clone(), vars),
        &*r.flat_kernel(place, vars),
        &x,
    );
}

#[test]
fn vehicles_limit_where_a_term_applies() {
    let mut s = constraint("c", "v", 0.0, "");
    s.vehicles = Some(vec!["UCAV2".into()]);
    let t = vehicle(declare1(&s));
    assert!(!t.applies(0) && t.applies(1));
    let mut p = spec("p", TermKind::Pairwise, "a.x - b.x");
    p.upper = Some(0.0);
    p.vehicles = Some(vec!["UCAV1".into(), "UCAV2".into()]);
    assert!(pair(declare1(&p)).applies(0, 1));
    p.vehicles = Some(vec!["UCAV1".into()]);
    assert!(!pair(declare1(&p)).applies(0, 1));
}

#[test]
fn evaluation_allocates_nothing() {
    let t = vehicle(declare1(&constraint("rich", RICH, 0.0, "")));
    let k = flat_kernel(&t, 0.37);
    let x = flat_point();
    let (mut v, mut j, mut h) = ([0.0; 1], [0.0; 13], [0.0; 91]);
    k.jacobian(&x, &mut v, &mut j);
    k.hessian_add(&x, &[1.0], &mut h);
    let before = allocs();
    for _ in 0..10 {
        k.value(&x, &mut v);
        k.jacobian(&x, &mut v, &mut j);
        k.hessian_add(&x, &[1.0], &mut h);
    }
    assert_eq!(allocs() - before, 0);
    assert!(v[0].is_finite() && h.iter().all(|x| x.is_finite()));
}

#[test]
fn the_documented_example_is_a_valid_terms_section() {
    let readme = std::fs::read_to_string(format!(
        "{}/../scenarios/README.md",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let section = &readme[readme.find("## Expression terms").unwrap()..];
    let start = section.find("```json\n").unwrap() + 8;
    let end = start + section[start..].find("```").unwrap();
    let block = section[start..end].trim();
    let terms = block.strip_prefix("\"terms\": ").unwrap();
    let sc = Scenario::from_json_str(&with_terms(terms)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sc.terms.len(), 4);
    let set = term_set(&sc.terms, &Mission::from_scenario(&sc)).unwrap();
    assert_eq!(set.vehicle.len(), 3);
    assert_eq!(set.pair.len(), 1);
}

#[test]
fn reserved_names_are_the_builtin_term_names() {
    for name in ["scenario1", "scenario2"] {
        let path = format!("{}/../scenarios/{name}.json", env!("CARGO_MANIFEST_DIR"));
        let m = Mission::from_scenario(&Scenario::load(path).unwrap());
        let mut builtin: Vec<String> = ctp_model::builtin::mission_terms(&m)
            .names()
            .into_iter()
            .filter(|n| !n.contains('.'))
            .collect();
        builtin.sort();
        builtin.dedup();
        let mut reserved: Vec<String> = RESERVED_TERM_NAMES.iter().map(|s| s.to_string()).collect();
        reserved.sort();
        assert_eq!(builtin, reserved, "{name}");
    }
}

/// `n` with a space between groups of three digits, as the docs write it.
fn spaced(n: usize) -> String {
    let d = n.to_string();
    let mut out = String::new();
    for (i, c) in d.chars().enumerate() {
        if i > 0 && (d.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

#[test]
fn the_expressions_page_states_the_limits_and_their_error() {
    let page = std::fs::read_to_string(format!(
        "{}/../docs/expressions.md",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    for (name, v, unit) in [
        ("MAX_LEN", MAX_LEN, " bytes"),
        ("MAX_NODES", MAX_NODES, ""),
        ("MAX_DEPTH", MAX_DEPTH, ""),
    ] {
        let row = format!("| `expr::{name}` | {}{unit} |", spaced(v));
        assert!(page.contains(&row), "docs/expressions.md lacks {row}");
    }
    let text = vec!["0.5*v"; 125_010].join(" + ");
    let e = err(&constraint("huge", &text, 0.0, "m/s"));
    assert!(
        page.contains(&format!("terms[0]: {e}\n")),
        "docs/expressions.md lacks {e}"
    );
}
