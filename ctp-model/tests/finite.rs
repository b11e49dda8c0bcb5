//! Every declared term is finite, with finite first and second
//! derivatives, at random points that include the degenerate ones: motion
//! exactly along an axis, coincident positions (an aircraft on an obstacle
//! centre, two aircraft at one point), zero acceleration. (Terms that read
//! the speed need it nonzero: the flatness map divides by |rho'|; the
//! model's v >= v_min > 0 keeps iterates away from that.)

use ctp_autodiff::check::check_term;
use ctp_model::bspline::Knots;
use ctp_model::builtin::mission_terms;
use ctp_model::declare::{Kind, PairPlace};
use ctp_model::problems::window_for;
use ctp_model::scenario::Scenario;
use ctp_model::Mission;
use proptest::prelude::*;

fn mission() -> Mission {
    let p = format!("{}/../scenarios/scenario2.json", env!("CARGO_MANIFEST_DIR"));
    Mission::from_scenario(&Scenario::load(p).unwrap())
}

/// Four control points (km) of a shape: 0 random (vertical too, when the
/// step has no horizontal part), 1 exactly along x, 2 exactly along y
/// (due north), 3 collinear and equally spaced (zero acceleration), 4 all
/// on one point (an obstacle centre or another aircraft).
fn points(shape: u8, base: [f64; 3], step: [f64; 3], noise: [f64; 12]) -> [f64; 12] {
    std::array::from_fn(|k| {
        let (i, c) = (k / 3, k % 3);
        let f = i as f64;
        match shape {
            0 => base[c] + step[c] * f + noise[k],
            1 => base[c] + if c == 0 { 1.5 * f } else { 0.0 },
            2 => base[c] + if c == 1 { 1.5 * f } else { 0.0 },
            3 => base[c] + step[c] * f,
            _ => base[c],
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn point_terms_are_finite_everywhere(
        shape in 0u8..5,
        obstacle in any::<bool>(),
        base in prop::array::uniform3(0.0f64..40.0),
        step in prop::array::uniform3(-2.0f64..2.0),
        noise in prop::array::uniform12(-0.3f64..0.3),
        t in 0.3f64..8.0,
        tau in 0.0f64..1.0,
    ) {
        let ms = mission();
        let terms = mission_terms(&ms);
        let knots = Knots::new(20);
        let mut base = base;
        if obstacle {
            // sit on a threat's centre (and so on its vertical axis)
            base = ms.threats[0].center.map(|c| c / 1000.0);
        }
        let cps = points(shape, base, step, noise);
        let mut x = [0.0; 13];
        x[..12].copy_from_slice(&cps);
        x[12] = t;
        for term in &terms.vehicle {
            let reads_speed = term.inputs().velocity || term.inputs().acceleration;
            if reads_speed && shape == 4 {
                continue; // |rho'| = 0: no speed
            }
            let k = term.flat_kernel(1, knots.basis_at(tau), tau, ms.g, 1.0, std::array::from_fn(|i| i));
            let w = vec![1.0; k.outputs()];
            let rep = check_term(&*k, &x, &w);
            prop_assert!(!rep.non_finite, "{} not finite at shape {shape}: {x:?}", term.name());
            if term.kind() == Kind::Path && !reads_speed {
                prop_assert!(rep.max() < 1e-5, "{}: {rep:?}", term.name());
            }
        }
    }

    #[test]
    fn pairwise_terms_are_finite_at_coincidence(
        base in prop::array::uniform3(0.0f64..40.0),
        coincide in any::<bool>(),
        noise in prop::array::uniform12(-0.3f64..0.3),
        frac in 0.0f64..1.0,
        ratio in 0.8f64..1.0,
    ) {
        let ms = mission();
        let terms = mission_terms(&ms);
        let knots = Knots::new(20);
        let first = window_for(&knots, frac * ratio);
        for term in &terms.pair {
            let place = PairPlace {
                pair: (0, 1),
                j_early: true,
                early: knots.basis_at(frac),
                frac,
                late_knots: knots.clone(),
                late_first: first,
            };
            let mut x = [0.0; 32];
            for k in 0..12 {
                x[k] = base[k % 3] + if coincide { 0.0 } else { noise[k] };
            }
            x[12] = 4.0;
            for k in 13..31 {
                x[k] = base[(k - 13) % 3];
            }
            x[31] = 4.0 / ratio;
            let k = term.flat_kernel(place, std::array::from_fn(|i| i));
            let rep = check_term(&*k, &x, &[1.0]);
            prop_assert!(!rep.non_finite);
            prop_assert!(rep.max() < 1e-5, "{rep:?}");
        }
    }
}
