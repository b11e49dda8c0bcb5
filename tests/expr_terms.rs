//! Expression terms solve like the same terms written in Rust: scenario 1
//! with the speed floor `v >= 150 + 0.02 h` and a load cost, once as
//! expression terms (`ctp::model::expr`, the text of a scenario file's
//! `terms`) and once as the Rust `VehicleTerm`s of the worked examples,
//! through the library pipeline. Same operations, so the same solution bit
//! for bit.

use ctp::autodiff::{Out, Scalar};
use ctp::model::declare::{vehicle_term, Kind, Motion, Row, VehicleAt, VehicleTerm};
use ctp::model::expr::{term_set, TermKind, TermSpec};
use ctp::model::scenario::Scenario;
use ctp::model::Mission;
use ctp::pipeline::{solve, SolveOptions, SolveReport};

#[path = "../examples/speed_floor.rs"]
#[allow(dead_code)]
mod speed_floor;

/// `0.01 n_h^2`, integrated.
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

fn run(sc: &Scenario, opts: &SolveOptions) -> SolveReport {
    let r = solve(sc, opts).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.success(), "{}", r.verdict());
    r
}

#[test]
fn expression_terms_solve_bit_for_bit_like_rust_terms() {
    let sc = Scenario::load("scenarios/scenario1.json").unwrap();
    let mission = Mission::from_scenario(&sc);
    let specs = [
        TermSpec::path("speed_floor", "v - (150 + 0.02*h)", Some(0.0), None, "m/s"),
        TermSpec::cost("load", TermKind::RunningCost, "n_h^2", 0.01),
    ];
    let by_expr = SolveOptions {
        terms: term_set(&specs, &mission).unwrap(),
        ..SolveOptions::default()
    };
    let mut by_rust = SolveOptions::default();
    by_rust
        .terms
        .vehicle
        .push(vehicle_term(speed_floor::SpeedFloor));
    by_rust.terms.vehicle.push(vehicle_term(Load));

    let (e, r) = (run(&sc, &by_expr), run(&sc, &by_rust));
    assert_eq!(e.terms, r.terms);
    assert!(e.terms.iter().any(|t| t == "speed_floor"));
    assert_eq!(e.check.objective.to_bits(), r.check.objective.to_bits());
    assert_eq!(e.iterations(), r.iterations());
    for (a, b) in e.trajectories.iter().zip(&r.trajectories) {
        assert_eq!(a.duration.to_bits(), b.duration.to_bits());
        assert_eq!(a.spline.control_points, b.spline.control_points);
    }
    // the floor binds: without it the optimum climbs to the 8 km ceiling
    let top = e
        .trajectories
        .iter()
        .flat_map(|t| (0..=2000).map(move |i| t.spline.eval(i as f64 / 2000.0).p[2]))
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(top <= 7500.0 + 0.1, "highest altitude {top} m");
}

/// The scenario file's `terms` reach the pipeline (`pipeline::scenario_terms`)
/// and solve bit for bit like the same terms written in Rust.
#[test]
fn scenario_file_terms_solve_like_rust_terms() {
    let text = std::fs::read_to_string("scenarios/scenario1.json").unwrap();
    let i = text.rfind('}').unwrap();
    let text = format!(
        "{},\n\"terms\": [{{\"name\": \"speed_floor\", \"kind\": \"path\", \"expr\": \"v - (150 + 0.02*h)\", \"lower\": 0, \"units\": \"m/s\"}}, {{\"name\": \"load\", \"kind\": \"running_cost\", \"expr\": \"n_h^2\", \"weight\": 0.01}}]\n}}",
        text[..i].trim_end()
    );
    let with_terms = Scenario::from_json_str(&text).unwrap();
    let plain = Scenario::load("scenarios/scenario1.json").unwrap();
    let mut by_rust = SolveOptions::default();
    by_rust
        .terms
        .vehicle
        .push(vehicle_term(speed_floor::SpeedFloor));
    by_rust.terms.vehicle.push(vehicle_term(Load));
    let e = run(&with_terms, &SolveOptions::default());
    let r = run(&plain, &by_rust);
    assert_eq!(e.terms, r.terms);
    assert_eq!(e.check.objective.to_bits(), r.check.objective.to_bits());
    for (a, b) in e.trajectories.iter().zip(&r.trajectories) {
        assert_eq!(a.spline.control_points, b.spline.control_points);
    }
    let rep = ctp::model::verify::check_terms(
        &e.mission,
        &ctp::pipeline::all_terms(&with_terms, &e.mission, &SolveOptions::default()).unwrap(),
        &e.trajectories,
        &ctp::model::verify::CheckOptions::for_mission(&e.mission),
    );
    assert!(rep.holds(), "{:?}", rep.violations);
}
