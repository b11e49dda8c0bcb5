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

/// Scenario 1 with a no-fly zone of `radius` behind UCAV1's AAR centre on
/// its attack heading, `back` m from the centre to the zone's rim and
/// `side` m to the left of the heading.
fn zone_behind_aar(radius: f64, back: f64, side: f64) -> Scenario {
    let mut sc = scenario1();
    let a = sc.aar_center(0);
    let psi = sc.vehicles[0].attack_heading_rad();
    let (u, n) = ([psi.cos(), psi.sin()], [-psi.sin(), psi.cos()]);
    let d = radius + back;
    sc.no_fly_zones.push(NoFlyZone {
        name: "RIM".into(),
        center: [a[0] - d * u[0] + side * n[0], a[1] - d * u[1] + side * n[1]],
        radius,
    });
    sc
}

#[test]
fn an_attack_heading_through_a_zone_within_the_turn_radius_is_refused() {
    // the AAR centre on the rim, the attack heading pointing out of the
    // zone: every approach within the minimum turn radius crosses it
    let m = impossible(&zone_behind_aar(2000.0, 0.0, 0.0));
    assert!(m.contains("nofly.RIM of UCAV1"), "{m}");
    assert!(m.contains("terminal.heading"), "{m}");
    assert!(m.contains("minimum turn radius"), "{m}");
    assert!(!m.contains("UCAV2"), "{m}");
    // the same behind a threat (a hemisphere: the cut must hold in 3-D)
    let mut sc = scenario1();
    let a = sc.aar_center(0);
    let psi = sc.vehicles[0].attack_heading_rad();
    let r = 6000.0;
    let back = (r * r - a[2] * a[2]).sqrt() - 150.0;
    sc.threats.push(ctp::model::scenario::Threat {
        name: "DOME".into(),
        center: [a[0] - back * psi.cos(), a[1] - back * psi.sin(), 0.0],
        radius: r,
    });
    let m = impossible(&sc);
    assert!(m.contains("threat.DOME of UCAV1"), "{m}");
    assert!(m.contains("minimum turn radius"), "{m}");
}

#[test]
fn an_approach_with_room_to_turn_is_not_refused() {
    let ok = |sc: &Scenario| {
        let mission = ctp::pipeline::mission(sc, &SolveOptions::default()).unwrap();
        let terms = ctp::pipeline::all_terms(sc, &mission, &SolveOptions::default()).unwrap();
        ctp::pipeline::static_checks(&mission, &terms)
    };
    // beside the heading (the zone's rim touches the approach line), and
    // far enough behind the box for a turn
    assert!(ok(&zone_behind_aar(2000.0, 0.0, 2300.0)).is_ok());
    assert!(ok(&zone_behind_aar(2000.0, 3000.0, 0.0)).is_ok());
    assert!(ok(&zone_behind_aar(2000.0, 0.0, 0.0)).is_err());
}

#[test]
fn the_bundled_and_generated_scenarios_pass_the_static_checks() {
    use ctp::generate::{generate_with, Arrival, Generate, Layout};
    let mut all = Vec::new();
    for name in ["scenario1", "scenario2", "crossing"] {
        all.push(
            Scenario::load(format!(
                "{}/scenarios/{name}.json",
                env!("CARGO_MANIFEST_DIR")
            ))
            .unwrap(),
        );
    }
    for layout in [Layout::Lanes, Layout::Crossing] {
        for arrival in [Arrival::Simultaneous, Arrival::Sequence] {
            for (vehicles, seed) in [(2, 1), (4, 2), (8, 3), (16, 4)] {
                all.push(
                    generate_with(&Generate {
                        vehicles,
                        seed,
                        layout,
                        arrival,
                    })
                    .unwrap(),
                );
            }
        }
    }
    for sc in &all {
        let mission = ctp::pipeline::mission(sc, &SolveOptions::default()).unwrap();
        let terms = ctp::pipeline::all_terms(sc, &mission, &SolveOptions::default()).unwrap();
        if let Err(e) = ctp::pipeline::static_checks(&mission, &terms) {
            panic!("{}: {e}", sc.name);
        }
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
fn an_arrival_time_no_aircraft_can_make_is_locally_infeasible_naming_its_rows() {
    // T <= 60 s: 27 km at 300 m/s take 90 s. Rows of the unknown duration
    // are not judged statically; the SQP finds the stationary point of the
    // violation within a few dozen iterations and names the rows
    let mut sc = scenario1();
    let mut early = TermSpec::path("early", "T", None, Some(60.0), "s");
    early.kind = TermKind::Terminal;
    sc.terms.push(early);
    let r = solve(&sc, &SolveOptions::default()).unwrap();
    assert_eq!(r.status, ctp::solvers::Status::LocallyInfeasible);
    assert_eq!(r.stages.len(), 1, "the pipeline stops after the stage");
    let st = &r.stages[0];
    assert!(st.iterations <= 60, "{} iterations", st.iterations);
    let named = st
        .message
        .split_once("rows that stay violated: ")
        .map(|(_, rest)| rest.to_string())
        .unwrap_or_default();
    assert!(
        named.starts_with("UCAV2.early") || named.starts_with("UCAV1.early"),
        "{}",
        st.message
    );
    assert!(named.contains("UCAV1.early") && named.contains("UCAV2.early"));
    // the run's message ends with that cause
    let cause = r.failure_cause(5);
    let tail = cause.lines().last().unwrap_or_default();
    assert!(
        tail.contains("locally infeasible") && tail.contains("UCAV1.early"),
        "{cause}"
    );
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
