//! Planning margins (constraint tightening): the plans are made for a
//! tighter mission than the one the flight is judged against, so the drift
//! between re-plans has room. A measured state that has drifted into the
//! margin would make the re-plan's start infeasible: for that re-plan the
//! bound it crosses is moved half a margin beyond the measured value
//! (room to turn back; never beyond the mission's own bound), and it is
//! tightened again for the next one.

use crate::replan::Event;
use ctp_model::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// Planning margins: the plan and every re-plan are made for the mission
/// tightened by these (obstacle radii, the safety radius and pop-up radii
/// grown, the area and the altitude limits shrunk by `distance_m`, the
/// speed limits by `speed_mps`); the flight is judged against the mission
/// itself, so a margin is room for the drift between re-plans.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanMargin {
    /// m.
    pub distance_m: f64,
    /// m/s.
    pub speed_mps: f64,
}

impl PlanMargin {
    /// Both finite and >= 0.
    pub fn validate(&self) -> Result<(), String> {
        for (k, x) in [("distance", self.distance_m), ("speed", self.speed_mps)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(format!("{k} margin = {x}: must be a finite number >= 0"));
            }
        }
        Ok(())
    }
    /// The scenario the plans are made for.
    pub fn tighten(&self, sc: &Scenario) -> Scenario {
        let (d, v) = (self.distance_m, self.speed_mps);
        let mut s = sc.clone();
        s.area.x = [s.area.x[0] + d, s.area.x[1] - d];
        s.area.y = [s.area.y[0] + d, s.area.y[1] - d];
        s.limits.h = [s.limits.h[0] + d, s.limits.h[1] - d];
        s.limits.v = [s.limits.v[0] + v, s.limits.v[1] - v];
        s.safety_radius += d;
        for t in &mut s.threats {
            t.radius += d;
        }
        for z in &mut s.no_fly_zones {
            z.radius += d;
        }
        s
    }
    /// An event as planned for (a pop-up obstacle's radius grown).
    pub fn tighten_event(&self, e: &Event) -> Event {
        let mut e = e.clone();
        match &mut e {
            Event::Threat { radius, .. } | Event::NoFlyZone { radius, .. } => {
                *radius += self.distance_m
            }
            _ => {}
        }
        e
    }
}

/// A measured aircraft: name, position, airspeed.
pub(super) type Measured = (String, [f64; 3], f64);

fn loosen(b: &mut [f64; 2], x: f64, outer: [f64; 2], margin: f64) {
    if x < b[0] {
        b[0] = (x - 0.5 * margin).max(outer[0]);
    }
    if x > b[1] {
        b[1] = (x + 0.5 * margin).min(outer[1]);
    }
}

/// Move the bounds of `sc` (a tightened mission) that the measured states
/// cross half a margin beyond them, never beyond the mission's own
/// (`base`; a pop-up obstacle, absent from `base`: its radius without the
/// margin).
pub(super) fn relax(sc: &mut Scenario, base: &Scenario, margin: &PlanMargin, m: &[Measured]) {
    let (dm, vm) = (margin.distance_m, margin.speed_mps);
    for (_, p, v) in m {
        loosen(&mut sc.area.x, p[0], base.area.x, dm);
        loosen(&mut sc.area.y, p[1], base.area.y, dm);
        loosen(&mut sc.limits.h, p[2], base.limits.h, dm);
        loosen(&mut sc.limits.v, *v, base.limits.v, vm);
        for t in &mut sc.threats {
            let own = base
                .threats
                .iter()
                .find(|b| b.name == t.name)
                .map_or(t.radius - margin.distance_m, |b| b.radius);
            let d = (0..3)
                .map(|i| (p[i] - t.center[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d < t.radius {
                t.radius = (d - 0.5 * dm).max(own);
            }
        }
        for z in &mut sc.no_fly_zones {
            let own = base
                .no_fly_zones
                .iter()
                .find(|b| b.name == z.name)
                .map_or(z.radius - margin.distance_m, |b| b.radius);
            let d = (p[0] - z.center[0]).hypot(p[1] - z.center[1]);
            if d < z.radius {
                z.radius = (d - 0.5 * dm).max(own);
            }
        }
    }
    for (i, a) in m.iter().enumerate() {
        for b in &m[i + 1..] {
            let d = (0..3)
                .map(|k| (a.1[k] - b.1[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d < sc.safety_radius {
                sc.safety_radius = (d - 0.5 * dm).max(base.safety_radius);
            }
        }
    }
}

/// Put the tightened bounds of `tight` back into `sc` (a re-plan's
/// derived mission, made with relaxed bounds); obstacles `tight` does not
/// have (popped up in this re-plan) keep theirs.
pub(super) fn restore(sc: &mut Scenario, tight: &Scenario) {
    sc.area = tight.area.clone();
    sc.limits = tight.limits.clone();
    sc.safety_radius = tight.safety_radius;
    for t in &mut sc.threats {
        if let Some(x) = tight.threats.iter().find(|x| x.name == t.name) {
            t.radius = x.radius;
        }
    }
    for z in &mut sc.no_fly_zones {
        if let Some(x) = tight.no_fly_zones.iter().find(|x| x.name == z.name) {
            z.radius = x.radius;
        }
    }
}
