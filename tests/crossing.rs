//! The bundled `crossing` scenario: two aircraft whose straight paths cross
//! at the same moment, so separation binds. Collision rows at the sampled
//! common times alone leave the aircraft 475 m apart in between; the
//! pairwise refinement of the fine common-time grid must repair that, for
//! every backend.

use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions};

fn crossing() -> Scenario {
    Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/crossing.json"
    ))
    .unwrap()
}

#[test]
fn every_backend_keeps_d_safe_between_the_sampled_common_times() {
    let sc = crossing();
    for b in ctp::solvers::available_backends() {
        let r = solve(
            &sc,
            &SolveOptions {
                solver: b.into(),
                ..SolveOptions::default()
            },
        )
        .unwrap();
        assert!(r.success(), "{b}: {}", r.verdict());
        // the check's fine common-time grid (20 x N_c) holds d_safe ...
        assert!(
            r.check.min_separation_m >= sc.safety_radius - 0.01,
            "{b}: {} m",
            r.check.min_separation_m
        );
        // ... and a grid 50 times finer still finds at most centimetres
        // between its points (5.8 cm measured for the SQP: the guarantee
        // is the checked grid's)
        let t = &r.trajectories;
        let tmin = t[0].duration.min(t[1].duration);
        let closest = (0..=100_000)
            .map(|i| {
                let time = tmin * i as f64 / 100_000.0;
                let a = t[0].spline.eval(time / t[0].duration).p;
                let b = t[1].spline.eval(time / t[1].duration).p;
                ctp::model::problems::dist3(&a, &b)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(closest >= sc.safety_radius - 0.1, "{b}: {closest} m");
        // separation binds: the optimum sits on it. An interior-point
        // solution stops about mu / lambda off a row with a small
        // multiplier: with the multipliers carried across grids ctp's Ipopt
        // ends 2.1 m off (J 0.379928, as when it ended 0.1 m off; the SQP's
        // and the ALM's 0.379915, on it)
        let slack = if b == "ipopt" { 5.0 } else { 1.0 };
        assert!(closest < sc.safety_radius + slack, "{b}: {closest} m");
        assert!(r.refinement_points > 0, "{b}: needed pairwise points");
    }
}

#[test]
fn without_refinement_the_hole_between_sampled_times_is_reported() {
    let r = solve(
        &crossing(),
        &SolveOptions {
            refine: false,
            ..SolveOptions::default()
        },
    )
    .unwrap();
    assert!(!r.success());
    assert!(
        r.check.min_separation_m < 490.0,
        "{}",
        r.check.min_separation_m
    );
    assert!(r.check.violations[0]
        .name
        .starts_with("separation[UCAV1,UCAV2][t="));
}
