//! The start of a re-plan from a measured state that lies outside the
//! re-plan's mission.
//!
//! Between re-plans the aircraft fly the plan's controls open loop, so the
//! disturbance carries the states off the plan: control noise on n_x
//! integrates into the airspeed, a gust into the altitude, and a plan that
//! flies on a limit (scenario 1 cruises at v_max, scenario 2 climbs to
//! h_max) is carried past it. Such a measured state is outside the
//! feasible set of every re-plan: the initial conditions Phi_0 (eq 24)
//! fix it, and the path rows (Table 1) forbid it at t = at. The margins
//! ([`super::margin`]) give room when they are large enough; when the
//! measured value is beyond the mission's own bound even so, the start is
//! put **on** the bound, the state's rate turned so that it does not point
//! out of it (at v_max, `n_x <= sin gamma`: v' <= 0 by eq 14; at h_max,
//! gamma <= 0, and at gamma = 0 `n_h cos mu <= 1`: h'' <= 0), and the
//! re-plan's log says which values it moved and by how much. The aircraft
//! itself is where it is: the flight check still judges the flown state.

use crate::replan::Event;
use ctp_model::flatness::State;
use ctp_model::scenario::{InitialControls, Scenario};

/// The `measured_state` event of aircraft `name` at state `x` for the
/// re-plan of `sc` (after the margins' relaxation), with the plan's
/// controls `planned` (mu in degrees, n_x, n_h); the notes say what was
/// put on a limit (empty: the state as measured).
pub(super) fn measured_start(
    sc: &Scenario,
    name: &str,
    x: &State,
    planned: InitialControls,
) -> (Event, Vec<String>) {
    let l = &sc.limits;
    let mut notes = Vec::new();
    let mut pos = [x[0], x[1], x[2]];
    let (mut v, mut ga) = (x[3], x[4]);
    let mut c = planned.clone();
    let put = |notes: &mut Vec<String>, what: &str, value: f64, bound: f64, unit: &str| {
        notes.push(format!(
            "{name} {what} {value:.3} {unit} put on the limit {bound} {unit}"
        ));
        bound
    };
    for (k, b, what) in [(0, sc.area.x, "x"), (1, sc.area.y, "y")] {
        if pos[k] < b[0] {
            pos[k] = put(&mut notes, what, pos[k], b[0], "m");
        } else if pos[k] > b[1] {
            pos[k] = put(&mut notes, what, pos[k], b[1], "m");
        }
    }
    let [glo, ghi] = l.gamma_deg.map(f64::to_radians);
    if ga < glo || ga > ghi {
        ga = put(
            &mut notes,
            "gamma",
            ga.to_degrees(),
            ga.clamp(glo, ghi).to_degrees(),
            "deg",
        )
        .to_radians();
    }
    let cos_mu = c.mu_rad().cos();
    if pos[2] > l.h[1] {
        pos[2] = put(&mut notes, "altitude", pos[2], l.h[1], "m");
        if ga > 0.0 {
            notes.push(format!("{name} gamma {:.3} -> 0 deg", ga.to_degrees()));
            ga = 0.0;
        }
        if cos_mu > 0.0 {
            c.n_h = c.n_h.min(ga.cos() / cos_mu).max(l.n_h[0]);
        }
    } else if pos[2] < l.h[0] {
        pos[2] = put(&mut notes, "altitude", pos[2], l.h[0], "m");
        if ga < 0.0 {
            notes.push(format!("{name} gamma {:.3} -> 0 deg", ga.to_degrees()));
            ga = 0.0;
        }
        if cos_mu > 0.0 {
            c.n_h = c.n_h.max(ga.cos() / cos_mu).min(l.n_h[1]);
        }
    }
    // after the altitude's rule, which may turn gamma
    if v > l.v[1] {
        v = put(&mut notes, "airspeed", v, l.v[1], "m/s");
        c.n_x = c.n_x.min(ga.sin()).max(l.n_x[0]);
    } else if v < l.v[0] {
        v = put(&mut notes, "airspeed", v, l.v[0], "m/s");
        c.n_x = c.n_x.max(ga.sin()).min(l.n_x[1]);
    }
    let controls = (c != planned).then(|| {
        if c.n_x != planned.n_x {
            notes.push(format!("{name} n_x {:.4} -> {:.4}", planned.n_x, c.n_x));
        }
        if c.n_h != planned.n_h {
            notes.push(format!("{name} n_h {:.4} -> {:.4}", planned.n_h, c.n_h));
        }
        c
    });
    let event = Event::MeasuredState {
        vehicle: name.to_string(),
        position: pos,
        speed: v,
        gamma_deg: ga.to_degrees(),
        heading_deg: ctp_model::flatness::wrap_angle(x[5]).to_degrees(),
        controls,
    };
    (event, notes)
}

#[cfg(test)]
mod tests {
    use super::measured_start;
    use crate::replan::Event;
    use ctp_model::scenario::{InitialControls, Scenario};

    fn scenario() -> Scenario {
        Scenario::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/scenario1.json"
        ))
        .unwrap()
    }

    fn planned() -> InitialControls {
        InitialControls {
            mu_deg: 10.0,
            n_x: 0.05,
            n_h: 1.2,
        }
    }

    #[test]
    fn a_state_inside_the_limits_is_the_start_as_measured() {
        let sc = scenario();
        let x = [1000.0, 2000.0, 3000.0, 250.0, 0.01, 0.3];
        let (e, notes) = measured_start(&sc, "UCAV1", &x, planned());
        assert!(notes.is_empty(), "{notes:?}");
        let Event::MeasuredState {
            position,
            speed,
            controls,
            ..
        } = e
        else {
            panic!("{e:?}")
        };
        assert_eq!(position, [1000.0, 2000.0, 3000.0]);
        assert_eq!(speed, 250.0);
        assert!(controls.is_none());
    }

    #[test]
    fn beyond_v_max_and_h_max_the_start_is_on_the_limits_pointing_in() {
        let sc = scenario();
        let (vmax, hmax) = (sc.limits.v[1], sc.limits.h[1]);
        let x = [1000.0, 2000.0, hmax + 6.3, vmax + 0.6, 0.02, 0.3];
        let (e, notes) = measured_start(&sc, "UCAV2", &x, planned());
        let Event::MeasuredState {
            position,
            speed,
            gamma_deg,
            controls,
            ..
        } = e
        else {
            panic!("{e:?}")
        };
        assert_eq!(position[2], hmax);
        assert_eq!(speed, vmax);
        assert!(gamma_deg <= 0.0);
        let c = controls.expect("controls turned inward");
        // v' = g (n_x - sin gamma) <= 0 and h'' <= 0 at gamma = 0
        assert!(c.n_x <= gamma_deg.to_radians().sin());
        assert!(c.n_h * c.mu_rad().cos() <= gamma_deg.to_radians().cos() + 1e-12);
        let all = notes.join("; ");
        assert!(
            all.contains("UCAV2 airspeed") && all.contains("UCAV2 altitude"),
            "{all}"
        );
    }
}
