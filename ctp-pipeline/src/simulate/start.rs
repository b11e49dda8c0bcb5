//! The start of a re-plan from a measured state: the `measured_state`
//! event of an aircraft in flight.
//!
//! Between re-plans the aircraft fly the plan's controls open loop, so the
//! disturbance carries the states off the plan: control noise on n_x
//! integrates into the airspeed, a gust into the altitude, and a plan that
//! flies on a limit (scenario 1 cruises at v_max, scenario 2 climbs to
//! h_max) is carried past it. The margins ([`super::margin`]) give room
//! when they are large enough; when the measured value is beyond the
//! mission's own bound even so, the start is put on the bound, its rate
//! turned inwards ([`crate::replan_start::onto_limits`]), and the re-plan's
//! log says which values it moved and by how much. The aircraft itself is
//! where it is: the flight check still judges the flown state.

use crate::replan::Event;
use crate::replan_start::{onto_limits, Start};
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
    let mut s = Start {
        position: [x[0], x[1], x[2]],
        speed: x[3],
        gamma_deg: x[4].to_degrees(),
        controls: planned.clone(),
    };
    let notes = onto_limits(sc, name, &mut s);
    let event = Event::MeasuredState {
        vehicle: name.to_string(),
        position: s.position,
        speed: s.speed,
        gamma_deg: s.gamma_deg,
        heading_deg: ctp_model::flatness::wrap_angle(x[5]).to_degrees(),
        controls: (s.controls != planned).then_some(s.controls),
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
