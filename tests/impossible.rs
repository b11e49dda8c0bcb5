//! Quick answers to impossible missions: the static checks of the fixed
//! initial and terminal data refuse them before any solve, naming the
//! term, the vehicle and the bound or obstacle; singular symbols are
//! warned about at load time, naming the smooth form.

use ctp::model::expr::{singular_warnings, TermKind, TermSpec};
use ctp::model::scenario::{NoFlyZone, Scenario};
use ctp::pipeline::{solve, SolveOptions};
use ctp::CtpError;

fn scenario1() -> Scenario {
    Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/scenario1.json"
    ))
    .unwrap()
}

fn impossible(sc: &Scenario) -> String {
    let mut stages = 0;
    match ctp::pipeline::solve_with(sc, &SolveOptions::default(), &mut |_| stages += 1) {
        Err(CtpError::Impossible(m)) => {
            assert_eq!(stages, 0, "no stage is solved");
            m
        }
        Err(e) => panic!("another error: {e}"),
        Ok(r) => panic!("solved: {}", r.verdict()),
    }
}

#[test]
fn a_bound_the_fixed_start_violates_is_refused_naming_term_vehicle_and_bound() {
    let mut sc = scenario1();
    // h <= 100 m; the aircraft start at 2000 m
    sc.terms
        .push(TermSpec::path("low", "h", None, Some(100.0), "m"));
    let m = impossible(&sc);
    assert!(m.contains("low of UCAV1"), "{m}");
    assert!(m.contains("low of UCAV2"), "{m}");
    assert!(m.contains("2000"), "{m}");
    assert!(m.contains("100"), "{m}");
}

#[test]
fn an_aar_inside_a_no_fly_zone_is_refused_naming_the_zone() {
    let mut sc = scenario1();
    let a = sc.aar_center(0);
    sc.no_fly_zones.push(NoFlyZone {
        name: "OVER_AAR".into(),
        center: [a[0] + 200.0, a[1] - 100.0],
        radius: 3000.0,
    });
    // the scenario itself is valid: only the static check knows
    let m = impossible(&sc);
    assert!(m.contains("nofly.OVER_AAR of UCAV1"), "{m}");
    assert!(m.contains("AAR box"), "{m}");
}

#[test]
fn the_bundled_scenarios_pass_the_static_checks() {
    for name in ["scenario1", "scenario2", "crossing"] {
        let sc = Scenario::load(format!(
            "{}/scenarios/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        let mission = ctp::pipeline::mission(&sc, &SolveOptions::default()).unwrap();
        let terms = ctp::pipeline::all_terms(&sc, &mission, &SolveOptions::default()).unwrap();
        ctp::pipeline::static_checks(&mission, &terms).unwrap();
    }
}

#[test]
fn a_cost_on_mu_is_warned_about_naming_the_smooth_form() {
    let sc = scenario1();
    let names: Vec<&str> = sc.vehicles.iter().map(|v| v.name.as_str()).collect();
    let bank = TermSpec::cost("bank", TermKind::RunningCost, "mu^2", 0.01);
    let w = singular_warnings(&[bank], &names, sc.gravity);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("term 'bank'") && w[0].contains("`B^2`"),
        "{w:?}"
    );
    let smooth = TermSpec::cost("bank", TermKind::RunningCost, "B^2", 0.01);
    assert!(singular_warnings(&[smooth], &names, sc.gravity).is_empty());
}

#[test]
fn a_failing_run_ends_its_message_with_a_cause() {
    // an iteration limit of 1: the stages stop at it; the message says so
    let mut opts = SolveOptions::default();
    opts.settings = opts.settings.with_max_iterations(1);
    let r = solve(&scenario1(), &opts).unwrap();
    assert!(!r.success());
    let cause = r.failure_cause(5);
    assert!(!cause.trim().is_empty());
    assert!(!cause.trim_end().ends_with(':'), "{cause}");
}
