//! Exact derivatives of every term agree with central finite differences:
//! each declared term alone (`check_term`, a step sweep) through both
//! transcriptions (flat kernels and collocation node kernels), at ordinary
//! and at degenerate points, and whole NLPs of both scenarios.

use ctp_autodiff::check::{check_nlp, check_term, TermReport};
use ctp_autodiff::Nlp;
use ctp_model::bspline::{Knots, Spline};
use ctp_model::builtin::mission_terms;
use ctp_model::declare::{Kind, NodePairPlace, PairPlace, NODE_WINDOW};
use ctp_model::problems::window_for;
use ctp_model::scenario::Scenario;
use ctp_model::{Mission, Problem1, Trajectory};

fn scenario(name: &str) -> Mission {
    let path = format!("{}/../scenarios/{name}.json", env!("CARGO_MANIFEST_DIR"));
    Mission::from_scenario(&Scenario::load(path).unwrap())
}

/// Deterministic pseudo-random numbers in [-1, 1] (`rand`'s seeded
/// xoshiro256++: the same numbers on every run).
struct Noise(rand::rngs::Xoshiro256PlusPlus);
impl Noise {
    fn new(seed: u64) -> Self {
        Self(rand::SeedableRng::seed_from_u64(seed))
    }
    fn next(&mut self) -> f64 {
        rand::RngExt::random_range(&mut self.0, -1.0..=1.0)
    }
}

/// A curved, perturbed version of the straight-line guess, with different
/// durations per vehicle.
fn perturbed(start: &[Trajectory], rng: &mut Noise, amp: f64) -> Vec<Trajectory> {
    start
        .iter()
        .enumerate()
        .map(|(j, t)| {
            let cps = t
                .spline
                .control_points
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let bend = (i as f64 * 0.7).sin() * 1500.0;
                    [
                        p[0] + bend + amp * rng.next(),
                        p[1] + amp * rng.next(),
                        p[2] + 300.0 * (i as f64 * 0.4).cos() + 0.2 * amp * rng.next(),
                    ]
                })
                .collect();
            Trajectory {
                name: t.name.clone(),
                duration: t.duration * (1.0 + 0.07 * j as f64) + 5.0 * rng.next(),
                spline: Spline {
                    knots: t.spline.knots.clone(),
                    control_points: cps,
                },
            }
        })
        .collect()
}

fn check_problem(nlp: &dyn Nlp, x: &[f64], rng: &mut Noise, what: &str) {
    let lambda: Vec<f64> = (0..nlp.num_cons()).map(|_| rng.next()).collect();
    let rep = check_nlp(nlp, x, 0.7, &lambda, 1e-6, None);
    assert!(
        rep.gradient < 1e-6 && rep.jacobian < 1e-6 && rep.hessian < 1e-6,
        "{what}: derivative mismatch {rep:?}"
    );
}

#[test]
fn every_term_of_both_scenarios_matches_finite_differences() {
    let mut rng = Noise::new(42);
    for name in ["scenario1", "scenario2"] {
        let mission = scenario(name);
        let mut d = mission.discretization.clone();
        d.collocation_intervals = 8;
        let p4 = Problem1::new(mission)
            .to_virtual_time()
            .to_flat_outputs()
            .discretize(d)
            .unwrap();
        for round in 0..3 {
            let start = perturbed(&p4.initial_guess(), &mut rng, 400.0);
            let nlp = p4.build(&start).unwrap();
            let x = nlp.initial_point().to_vec();
            check_problem(&nlp, &x, &mut rng, &format!("{name} round {round}"));
        }
    }
}

/// Each vehicle on its own non-uniform knots (a re-plan solves on the
/// exact remainder's: a knot of multiplicity up to 3 mapped to 0, the
/// parent's knots, insertions): every row, pairwise ones with the later
/// vehicle's knots included, matches finite differences.
#[test]
fn every_term_on_per_vehicle_non_uniform_knots_matches_finite_differences() {
    let mut rng = Noise::new(11);
    for name in ["scenario1", "scenario2"] {
        let mission = scenario(name);
        let mut d = mission.discretization.clone();
        d.collocation_intervals = 8;
        let m = d.control_points;
        let mut p4 = Problem1::new(mission)
            .to_virtual_time()
            .to_flat_outputs()
            .discretize(d)
            .unwrap();
        let nv = p4.mission.vehicles.len();
        for j in 0..nv {
            // fewer uniform spans, brought back to m control points by
            // insertions, one knot repeated: different per vehicle
            let base = Spline::new(vec![[0.0; 3]; m - 3 - j]);
            let twice = 0.3 + 0.05 * j as f64;
            let knots = base
                .insert_knot(twice)
                .and_then(|s| s.insert_knot(twice))
                .unwrap()
                .with_control_points(m)
                .unwrap()
                .knots;
            assert!(!knots.is_uniform());
            p4.set_knots(j, knots).unwrap();
        }
        assert!(!p4.uniform_knots());
        for round in 0..2 {
            let start = perturbed(&p4.initial_guess(), &mut rng, 400.0);
            let nlp = p4.build(&start).unwrap();
            let x = nlp.initial_point().to_vec();
            // the point decodes onto the same knots
            for (a, b) in p4.decode(&x).iter().zip(&start) {
                assert_eq!(a.spline.knots, b.spline.knots);
            }
            check_problem(&nlp, &x, &mut rng, &format!("{name} round {round}"));
        }
        // a start on other knots, or knots of another count, are refused
        let uniform = Problem1::new(scenario(name))
            .to_virtual_time()
            .to_flat_outputs()
            .discretize(p4.discretization.clone())
            .unwrap()
            .initial_guess();
        assert!(p4.build(&uniform).is_err());
        assert!(p4.set_knots(0, Knots::new(m + 1)).is_err());
    }
}

#[test]
fn derivatives_hold_near_the_area_boundary() {
    let mut rng = Noise::new(7);
    let mut mission = scenario("scenario1");
    // shrink the area so the trajectories run along its edges
    mission.area = [[9990.0, 17010.0], [1990.0, 40000.0]];
    let mut d = mission.discretization.clone();
    d.collocation_intervals = 6;
    let p4 = Problem1::new(mission)
        .to_virtual_time()
        .to_flat_outputs()
        .discretize(d)
        .unwrap();
    let start = perturbed(&p4.initial_guess(), &mut rng, 5.0);
    let nlp = p4.build(&start).unwrap();
    let x = nlp.initial_point().to_vec();
    check_problem(&nlp, &x, &mut rng, "near boundary");
}

fn assert_term(rep: &TermReport, what: &str) {
    assert!(!rep.non_finite, "{what}: non-finite value or derivative");
    assert!(
        rep.max() < 1e-6,
        "{what}: derivative mismatch, Jacobian {:.2e} at {:?}, Hessian {:.2e} at {:?}",
        rep.jacobian,
        rep.worst_jacobian,
        rep.hessian,
        rep.worst_hessian
    );
}

/// Four control points (km) and T (100 s) of a point of the flat
/// transcription: a climbing turn near `centre` (km), or a degenerate
/// shape.
fn flat_point(shape: &str, centre: [f64; 3], rng: &mut Noise) -> [f64; 13] {
    let mut x = [0.0; 13];
    for i in 0..4 {
        let f = i as f64;
        let p = match shape {
            // along the y axis exactly (due north), constant speed
            "north" => [centre[0], centre[1] + 1.5 * f, centre[2]],
            // along the x axis exactly, zero acceleration
            "east" => [centre[0] + 1.5 * f, centre[1], centre[2]],
            // climbing turn with noise
            _ => {
                let a = 0.4 * f;
                [
                    centre[0] + 8.0 * a.cos() + 0.05 * rng.next(),
                    centre[1] + 8.0 * a.sin() + 0.05 * rng.next(),
                    centre[2] + 0.2 * f + 0.05 * rng.next(),
                ]
            }
        };
        x[3 * i..3 * i + 3].copy_from_slice(&p);
    }
    x[12] = 3.1;
    x
}

/// Scaled node variables of the collocation transcription (x, y, h km; v
/// 100 m/s; gamma, psi rad; A, n_x, B g) and T (100 s).
fn node_point(centre: [f64; 3], psi: f64, rng: &mut Noise) -> [f64; 10] {
    [
        centre[0] + 0.1 * rng.next(),
        centre[1] + 0.1 * rng.next(),
        centre[2] + 0.1 * rng.next(),
        2.2 + 0.1 * rng.next(),
        0.05 * rng.next(),
        psi,
        1.0 + 0.2 * rng.next(),
        0.1 * rng.next(),
        0.3 * rng.next(),
        3.1,
    ]
}

fn weights(m: usize, rng: &mut Noise) -> Vec<f64> {
    (0..m).map(|_| 0.5 + rng.next()).collect()
}

#[test]
fn every_declared_term_matches_finite_differences_through_both_transcriptions() {
    let mut rng = Noise::new(5);
    for name in ["scenario1", "scenario2"] {
        let mission = scenario(name);
        let terms = mission_terms(&mission);
        let knots = Knots::new(20);
        for (j, v) in mission.vehicles.iter().enumerate() {
            let c = [
                v.aar_center[0] / 1000.0 - 5.0,
                v.aar_center[1] / 1000.0 - 5.0,
                3.0,
            ];
            for term in &terms.vehicle {
                for &tau in &[0.0, 0.37, 0.5, 1.0] {
                    for shape in ["turn", "north", "east"] {
                        let x = flat_point(shape, c, &mut rng);
                        let k = term.flat_kernel(
                            j,
                            knots.basis_at(tau),
                            tau,
                            mission.g,
                            0.7,
                            std::array::from_fn(|i| i),
                        );
                        let w = weights(k.outputs(), &mut rng);
                        let what = format!("{name} {} flat tau={tau} {shape}", term.name());
                        assert_term(&check_term(&*k, &x, &w), &what);
                    }
                    for psi in [0.3, std::f64::consts::FRAC_PI_2, 0.0, -2.0] {
                        let x = node_point(c, psi, &mut rng);
                        let k =
                            term.node_kernel(j, tau, mission.g, 0.7, std::array::from_fn(|i| i));
                        let w = weights(k.outputs(), &mut rng);
                        let what = format!("{name} {} node tau={tau} psi={psi}", term.name());
                        assert_term(&check_term(&*k, &x, &w), &what);
                    }
                }
            }
        }
        for term in &terms.durations {
            for (b, _) in term.blocks().iter().enumerate() {
                let k = term.kernel(b, [0, 1]);
                let w = weights(k.outputs(), &mut rng);
                assert_term(&check_term(&*k, &[4.1, 4.6], &w), &format!("{name} timing"));
            }
        }
    }
}

#[test]
fn pairwise_terms_differentiate_through_both_durations_in_both_transcriptions() {
    let mut rng = Noise::new(3);
    let mission = scenario("scenario2");
    let terms = mission_terms(&mission);
    let knots = Knots::new(20);
    for term in &terms.pair {
        for &(frac, ratio, coincide) in &[
            (0.3, 0.93, false),
            (0.71, 0.88, false),
            (1.0, 0.95, false),
            (0.05, 1.0, false),
            (0.5, 1.0, true),
        ] {
            let first = window_for(&knots, frac * ratio);
            for j_early in [true, false] {
                let place = PairPlace {
                    pair: (0, 1),
                    j_early,
                    early: knots.basis_at(frac),
                    frac,
                    late_knots: knots.clone(),
                    late_first: first,
                };
                let mut x = [0.0; 32];
                for v in x.iter_mut().take(12) {
                    *v = 10.0 + if coincide { 0.0 } else { rng.next() };
                }
                x[12] = 4.5;
                for v in x.iter_mut().take(31).skip(13) {
                    *v = if coincide { 10.0 } else { 11.0 + rng.next() };
                }
                x[31] = 4.5 / ratio;
                let k = term.flat_kernel(place, std::array::from_fn(|i| i));
                let w = weights(k.outputs(), &mut rng);
                let what = format!("{} flat frac={frac} coincide={coincide}", term.name());
                assert_term(&check_term(&*k, &x, &w), &what);
                let n_c = 10;
                let place = NodePairPlace {
                    pair: (0, 1),
                    j_early,
                    frac,
                    n_c,
                    first: ((frac * ratio * n_c as f64).floor() as usize)
                        .saturating_sub(1)
                        .min(n_c + 1 - NODE_WINDOW),
                };
                let mut y = [0.0; 17];
                for v in y.iter_mut().take(3) {
                    *v = 10.0 + if coincide { 0.0 } else { rng.next() };
                }
                y[3] = 4.5;
                for v in y.iter_mut().take(16).skip(4) {
                    *v = if coincide { 10.0 } else { 11.0 + rng.next() };
                }
                y[16] = 4.5 / ratio;
                let k = term.node_kernel(place, std::array::from_fn(|i| i));
                let w = weights(k.outputs(), &mut rng);
                let what = format!("{} node frac={frac} coincide={coincide}", term.name());
                assert_term(&check_term(&*k, &y, &w), &what);
            }
        }
    }
}

#[test]
fn distance_terms_are_smooth_at_the_obstacle_centres() {
    // a spline point exactly on a threat's and a no-fly zone's centre: the
    // distance rows (their inner, polynomial part) are finite with finite derivatives there
    let mut rng = Noise::new(9);
    let mission = scenario("scenario1");
    let terms = mission_terms(&mission);
    let knots = Knots::new(20);
    for term in terms.vehicle.iter().filter(|t| t.kind() == Kind::Path) {
        for th in &mission.threats {
            let c = th.center.map(|v| v / 1000.0);
            let mut x = [0.0; 13];
            for i in 0..4 {
                x[3 * i..3 * i + 3].copy_from_slice(&c);
            }
            x[12] = 3.0;
            let k = term.flat_kernel(
                0,
                knots.basis_at(0.5),
                0.5,
                mission.g,
                1.0,
                std::array::from_fn(|i| i),
            );
            let w = weights(k.outputs(), &mut rng);
            let rep = check_term(&*k, &x, &w);
            if term.name() == "threats" || term.name() == "nofly" || term.name() == "area" {
                assert_term(&rep, &format!("{} at a threat centre", term.name()));
            }
        }
    }
}
