//! The bundled `crossing` scenario: two aircraft whose straight paths cross
//! at the same moment, so separation binds. Collision rows at the sampled
//! common times alone leave the aircraft 475 m apart in between; the
//! pairwise refinement at the continuous minima between the fine
//! common-time samples must repair that, for every backend, and the check
//! must report the continuous minimum.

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
        // the check's minimum is the continuous one: a grid 50 times finer
        // than its common-time samples finds nothing closer (to a
        // millimetre), and it holds d_safe to the check's tolerance (1 cm)
        let t = &r.trajectories;
        let tmin = t[0].duration.min(t[1].duration);
        let (closest, at) = (0..=100_000)
            .map(|i| {
                let time = tmin * i as f64 / 100_000.0;
                let a = t[0].spline.eval(time / t[0].duration).p;
                let b = t[1].spline.eval(time / t[1].duration).p;
                (ctp::model::problems::dist3(&a, &b), time)
            })
            .fold((f64::INFINITY, 0.0), |m, x| if x.0 < m.0 { x } else { m });
        let c = &r.check;
        assert!(
            c.min_separation_m <= closest + 1e-3,
            "{b}: check {} m, a 100 000-point grid {closest} m",
            c.min_separation_m
        );
        assert!(
            c.min_separation_m >= sc.safety_radius - 0.01,
            "{b}: {}",
            c.separation_line()
        );
        assert_eq!(
            c.min_separation_pair,
            Some(["UCAV1".to_string(), "UCAV2".to_string()])
        );
        // the reported time is where that distance is
        let t_min = c.min_separation_t_s.unwrap();
        let d_at = ctp::model::problems::dist3(
            &t[0].spline.eval(t_min / t[0].duration).p,
            &t[1].spline.eval(t_min / t[1].duration).p,
        );
        assert!(
            (d_at - c.min_separation_m).abs() < 1e-6,
            "{b}: {d_at} m at {t_min} s (the fine grid's closest at {at} s)"
        );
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
        r.check.separation_line()
    );
    assert!(r.check.violations[0]
        .name
        .starts_with("separation[UCAV1,UCAV2][t="));
}

/// The closest approach of every pair on a grid of 20 000 common times.
fn dense_min_separation(t: &[ctp::model::Trajectory]) -> f64 {
    let mut best = f64::INFINITY;
    for j in 0..t.len() {
        for k in j + 1..t.len() {
            let tmin = t[j].duration.min(t[k].duration);
            for i in 0..=20_000 {
                let time = tmin * i as f64 / 20_000.0;
                let a = t[j].spline.eval(time / t[j].duration).p;
                let b = t[k].spline.eval(time / t[k].duration).p;
                best = best.min(ctp::model::problems::dist3(&a, &b));
            }
        }
    }
    best
}

#[test]
fn generated_crossing_fleets_have_no_continuous_violation() {
    use ctp::generate::{generate_with, Arrival, Generate, Layout};
    for (vehicles, arrival) in [(2, Arrival::Simultaneous), (2, Arrival::Sequence)] {
        let sc = generate_with(&Generate {
            vehicles,
            seed: 1,
            layout: Layout::Crossing,
            arrival,
        })
        .unwrap();
        // the sequence on the default backend only, to keep the test short
        let backends: Vec<&str> = match arrival {
            Arrival::Simultaneous => ctp::solvers::available_backends(),
            Arrival::Sequence => vec!["sqp"],
        };
        for b in backends {
            let r = solve(
                &sc,
                &SolveOptions {
                    solver: b.into(),
                    ..SolveOptions::default()
                },
            )
            .unwrap();
            let what = format!("{} {b}", sc.name);
            assert!(r.success(), "{what}: {}", r.verdict());
            // every pairwise row of the last solve read the later vehicle
            // on its true span
            assert_eq!(r.window_misses, 0, "{what}");
            // the check's largest violation includes the continuous minima
            // between the samples of every path and pairwise term
            assert!(r.check.max_violation <= r.check.tolerance, "{what}");
            let dense = dense_min_separation(&r.trajectories);
            assert!(
                r.check.min_separation_m <= dense + 1e-3,
                "{what}: check {} m, dense grid {dense} m",
                r.check.min_separation_m
            );
            assert!(
                r.check.min_separation_m >= sc.safety_radius - 0.01,
                "{what}"
            );
            // the obstacles and the area are certified by the convex hull
            assert!(
                r.check
                    .certificates
                    .iter()
                    .filter(|c| c.term == "area"
                        || c.term.starts_with("nofly.")
                        || c.term.starts_with("threat."))
                    .all(|c| c.certified),
                "{what}: {:?}",
                r.check.certificates
            );
        }
    }
}

/// The pairwise rows read six control points of the later vehicle around
/// its tau at the build's durations: when the durations move, the later
/// vehicle's tau leaves that window and the row extrapolates a polynomial
/// piece. `window_misses` finds those rows with the error they make; a
/// build around the moved trajectories places every window again.
#[test]
fn pairwise_windows_that_the_durations_left_are_found_and_rebuilt() {
    let sc = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/scenario2.json"
    ))
    .unwrap();
    let mut p4 = ctp::pipeline::problem4(&sc, &SolveOptions::default()).unwrap();
    p4.separation_margin = f64::INFINITY;
    let start = p4.initial_guess();
    assert!(p4.window_misses(&start, &start).is_empty());
    // the later vehicles 25 % slower: tau_late = frac T_e / T_l moves by up
    // to a fifth of [0, 1], several spans of 17
    let mut moved = start.clone();
    for t in moved.iter_mut().skip(1) {
        t.duration *= 1.25;
    }
    let misses = p4.window_misses(&start, &moved);
    assert!(!misses.is_empty());
    let worst = misses.iter().map(|m| m.spans).max().unwrap();
    assert!(worst >= 2, "{worst} spans");
    for m in &misses {
        assert!(m.position_error_m.is_finite() && m.position_error_m >= 0.0);
        assert!(m.distance_error_m.abs() <= m.position_error_m + 1e-9);
    }
    // a straight line is reproduced by every piece: extrapolating one
    // errs only where the path bends (the initial guess has no bends)
    assert!(misses.iter().all(|m| m.position_error_m < 1.0));
    // a path that is no single cubic is not: the later vehicles' control
    // points on a wave
    for t in moved.iter_mut().skip(1) {
        for (i, c) in t.spline.control_points.iter_mut().enumerate() {
            c[0] += 2_000.0 * (1.7 * i as f64).sin();
        }
    }
    let bent = p4.window_misses(&start, &moved);
    assert!(
        bent.iter().any(|m| m.position_error_m > 10.0),
        "{:?}",
        bent.iter().map(|m| m.position_error_m).fold(0.0, f64::max)
    );
    assert!(p4.window_misses(&moved, &moved).is_empty());
}
