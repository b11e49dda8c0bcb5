//! The flatness map is right: integrating eqs (14)-(15) forward in true time
//! with the recovered controls reproduces the B-spline.

use ctp_model::bspline::Spline;
use ctp_model::flatness::{rk4_step, Controls, State};
use ctp_model::scenario::Scenario;
use ctp_model::{Mission, Problem1, Trajectory};

#[test]
fn forward_integration_reproduces_a_curved_climbing_turning_spline() {
    // a spiralling climb: heading turns through ~200 degrees, altitude +1.5 km
    let m = 14;
    let cps: Vec<[f64; 3]> = (0..m)
        .map(|i| {
            let a = i as f64 / (m - 1) as f64 * 3.5;
            [
                8000.0 * a.sin(),
                8000.0 * (1.0 - a.cos()),
                2000.0 + 1500.0 * (i as f64 / (m - 1) as f64).powi(2),
            ]
        })
        .collect();
    let traj = Trajectory {
        name: "A".into(),
        duration: 150.0,
        spline: Spline::new(cps),
    };
    let g = 9.81;
    let p2 = {
        let path = format!("{}/../scenarios/scenario1.json", env!("CARGO_MANIFEST_DIR"));
        Problem1::new(Mission::from_scenario(&Scenario::load(path).unwrap()))
    };
    let st0 = traj.state(0.0, g);
    let mut x: State = [
        st0.pos[0], st0.pos[1], st0.pos[2], st0.v, st0.gamma, st0.psi,
    ];
    let controls = |t: f64| {
        let s = traj.state(t / traj.duration, g);
        Controls {
            a: s.a,
            n_x: s.n_x,
            b: s.b,
        }
    };
    let f = |t: f64, x: &State| p2.dynamics(x, &controls(t));
    let dt = 0.01;
    let steps = (traj.duration / dt).round() as usize;
    let mut worst: f64 = 0.0;
    let mut turned: f64 = 0.0;
    for k in 0..steps {
        let t = k as f64 * dt;
        x = rk4_step(&x, t, dt, &f);
        let s = traj.spline.eval((t + dt) / traj.duration);
        let d =
            ((x[0] - s.p[0]).powi(2) + (x[1] - s.p[1]).powi(2) + (x[2] - s.p[2]).powi(2)).sqrt();
        worst = worst.max(d);
        turned = turned.max((x[5] - st0.psi).abs());
    }
    assert!(traj.duration >= 120.0);
    assert!(
        turned > 2.5,
        "the test path must turn (turned {turned} rad)"
    );
    assert!(x[2] - st0.pos[2] > 1000.0, "the test path must climb");
    assert!(
        worst < 1.0,
        "forward integration departs from the spline by {worst} m"
    );
    eprintln!(
        "flatness round trip: max deviation {worst:.3e} m over {} s",
        traj.duration
    );
}
