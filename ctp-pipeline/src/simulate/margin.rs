//! Planning margins (constraint tightening): the plans are made for a
//! tighter mission than the one the flight is judged against, so the drift
//! between re-plans has room. A measured state that has drifted into the
//! margin would make the re-plan's start infeasible: for that re-plan the
//! bound it crosses is moved half a margin beyond the measured value
//! (room to turn back; never beyond the mission's own bound), and it is
//! tightened again for the next one.

use crate::replan::Event;
use ctp_model::scenario::{InitialControls, Limits, Scenario};
use ctp_model::termspec::TermSpec;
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

/// A measured aircraft at a re-plan.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Measured {
    pub name: String,
    /// m.
    pub position: [f64; 3],
    /// Airspeed, m/s.
    pub speed: f64,
    /// Vertical speed (air-relative), m/s.
    pub climb: f64,
    /// Vertical acceleration at the start, m/s^2: eqs (14)-(15) with the
    /// plan's controls, `g (n_x sin gamma + n_h cos mu cos gamma - 1)`.
    pub climb_accel: f64,
    /// The first knot span of the re-plan in true time, s: the remaining
    /// duration over `m - 3`.
    pub span_s: f64,
    /// The vertical acceleration the limits allow at the start, m/s^2:
    /// `[lowest, highest]`.
    pub accel_limits: [f64; 2],
}

impl Measured {
    /// Aircraft `name` at state `x` flying the controls `c` (mu in
    /// degrees), the re-plan's first knot span `span_s`.
    pub fn new(
        name: &str,
        x: &ctp_model::flatness::State,
        c: &InitialControls,
        span_s: f64,
        g: f64,
        l: &Limits,
    ) -> Measured {
        let (v, ga) = (x[3], x[4]);
        let (s, co) = ga.sin_cos();
        let climb_accel = g * (c.n_x * s + c.n_h * c.mu_rad().cos() * co - 1.0);
        // the smooth bank rows (|mu| < 90 deg) hold n_h cos mu >= n_h_min
        // cos(mu_max) >= 0: zero g at the least; n_h_max cos 0 at the most
        let mu_max = l.mu_deg[0].abs().max(l.mu_deg[1].abs()).to_radians();
        let a_lo = l.n_h[0].max(0.0) * mu_max.cos();
        let nx = [l.n_x[0] * s, l.n_x[1] * s];
        let accel_limits = [
            g * (nx[0].min(nx[1]) + a_lo * co - 1.0),
            g * (nx[0].max(nx[1]) + l.n_h[1] * co - 1.0),
        ];
        Measured {
            name: name.to_string(),
            position: [x[0], x[1], x[2]],
            speed: v,
            climb: v * s,
            climb_accel,
            span_s,
            accel_limits,
        }
    }

    /// Where and when the climb (or dive) stops at the soonest: the
    /// vertical acceleration at the start held over the first knot span
    /// (the initial conditions fix the first three control points, so only
    /// the fourth bends that span), then the limits'
    /// ([`Self::accel_limits`]); `(altitude m, time s)`.
    pub fn level_off(&self) -> (f64, f64) {
        let (h, w) = (self.position[2], self.climb);
        if w == 0.0 || !w.is_finite() {
            return (h, 0.0);
        }
        let up = w > 0.0;
        let lim = if up {
            self.accel_limits[0]
        } else {
            self.accel_limits[1]
        };
        let a0 = self.climb_accel;
        let t1 = self.span_s.max(0.0);
        let stops = (up && a0 < 0.0) || (!up && a0 > 0.0);
        if stops && -w / a0 <= t1 {
            return (h - 0.5 * w * w / a0, -w / a0);
        }
        // still moving the same way at the span's end
        let (h1, w1) = (h + w * t1 + 0.5 * a0 * t1 * t1, w + a0 * t1);
        if lim * w >= 0.0 {
            // the limits cannot stop it: only the bound's own value applies
            let far = if up { f64::INFINITY } else { f64::NEG_INFINITY };
            return (far, f64::INFINITY);
        }
        (h1 - 0.5 * w1 * w1 / lim, t1 - w1 / lim)
    }
}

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
/// margin). The altitude counts where the climb or dive stops at the
/// soonest ([`Measured::level_off`]), and its bound comes back to the
/// tightened one after it ([`ramp_terms`]). Returns a note per aircraft
/// whose altitude moved a bound.
pub(super) fn relax(
    sc: &mut Scenario,
    base: &Scenario,
    margin: &PlanMargin,
    m: &[Measured],
) -> Vec<String> {
    let (dm, vm) = (margin.distance_m, margin.speed_mps);
    let tight_h = sc.limits.h;
    let mut needs = Vec::new();
    for ms in m {
        let (p, v) = (ms.position, ms.speed);
        loosen(&mut sc.area.x, p[0], base.area.x, dm);
        loosen(&mut sc.area.y, p[1], base.area.y, dm);
        let (level, t_level) = ms.level_off();
        // the highest and the lowest altitude of its start
        let (lo, hi) = if ms.climb > 0.0 {
            (p[2], level.max(p[2]))
        } else {
            (level.min(p[2]), p[2])
        };
        loosen(&mut sc.limits.h, lo, base.limits.h, dm);
        loosen(&mut sc.limits.h, hi, base.limits.h, dm);
        needs.push(([lo, hi], t_level));
        loosen(&mut sc.limits.v, v, base.limits.v, vm);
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
                .map(|k| (a.position[k] - b.position[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d < sc.safety_radius {
                sc.safety_radius = (d - 0.5 * dm).max(base.safety_radius);
            }
        }
    }
    ramp_terms(sc, base, dm, tight_h, m, &needs)
}

/// The prefix of the altitude ramp terms: `simulate_h_ramp_hi{j}` and
/// `simulate_h_ramp_lo{j}` for aircraft `j`.
pub(super) const RAMP: &str = "simulate_h_ramp_";

/// With the altitude bounds of `sc` relaxed from `tight` for the measured
/// aircraft `m` (their `needs`: the lowest and highest altitude each
/// reaches before it levels off, and when), hold every aircraft to the tightened bound again once
/// it can be: a path term per aircraft, `h - e (1 - tanh((t - t_c) / s))
/// / 2 <= tight` (or `+ ... >= tight` below), with `e` its own need beyond
/// the bound plus half the margin (0: the tightened bound throughout),
/// `s = max(span / 2, sqrt(e / a))` (the ramp's vertical acceleration at
/// most 0.39 `a`, `a` the smaller of the limits' vertical accelerations)
/// and `t_c` its level-off time plus `2 s` (the ramp at 98 % and more
/// until then). Returns a note per aircraft whose need moved a bound.
fn ramp_terms(
    sc: &mut Scenario,
    base: &Scenario,
    dm: f64,
    tight: [f64; 2],
    m: &[Measured],
    needs: &[([f64; 2], f64)],
) -> Vec<String> {
    let mut notes = Vec::new();
    let sides: Vec<usize> = (0..2).filter(|&k| sc.limits.h[k] != tight[k]).collect();
    if sides.is_empty() {
        return notes;
    }
    for (j, (ms, &(range, t_level))) in m.iter().zip(needs).enumerate() {
        for &k in &sides {
            let need = range[k];
            let (sign, beyond) = if k == 1 {
                (1.0, (need + 0.5 * dm).min(base.limits.h[1]) - tight[1])
            } else {
                (-1.0, tight[0] - (need - 0.5 * dm).max(base.limits.h[0]))
            };
            let inward = need > tight[1] && k == 1 || need < tight[0] && k == 0;
            let e = if inward { beyond.max(0.0) } else { 0.0 };
            let a = ms.accel_limits[0]
                .abs()
                .min(ms.accel_limits[1].abs())
                .max(1e-3);
            let s = (0.5 * ms.span_s).max((e / a).sqrt()).max(1e-3);
            let t_c = t_level.min(1e6) + 2.0 * s;
            let name = format!("{RAMP}{}{j}", if k == 1 { "hi" } else { "lo" });
            let expr = if e > 0.0 {
                let op = if k == 1 { "-" } else { "+" };
                format!("h {op} e * (1 - tanh((t - t_c) / s)) / 2")
            } else {
                "h".to_string()
            };
            let (lower, upper) = if k == 1 {
                (None, Some(tight[1]))
            } else {
                (Some(tight[0]), None)
            };
            let mut spec = TermSpec::path(&name, &expr, lower, upper, "m");
            spec.vehicles = Some(vec![ms.name.clone()]);
            if e > 0.0 {
                spec.constants = [("e", e), ("t_c", t_c), ("s", s)]
                    .into_iter()
                    .map(|(n, x)| (n.to_string(), x))
                    .collect();
                notes.push(format!(
                    "{} {} {} -> {:.1} m for this re-plan, back by t + {:.1} s (vertical speed {:.1} m/s: levels at {:.1} m at the soonest, t + {:.1} s)",
                    ms.name,
                    if k == 1 { "h_max" } else { "h_min" },
                    tight[k],
                    tight[k] + sign * e,
                    t_c + 2.0 * s,
                    ms.climb,
                    need,
                    t_level
                ));
            }
            sc.terms.push(spec);
        }
    }
    notes
}

/// Put the tightened bounds of `tight` back into `sc` (a re-plan's
/// derived mission, made with relaxed bounds); obstacles `tight` does not
/// have (popped up in this re-plan) keep theirs.
pub(super) fn restore(sc: &mut Scenario, tight: &Scenario) {
    sc.terms.retain(|t| !t.name.starts_with(RAMP));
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

#[cfg(test)]
mod tests {
    use super::*;
    use ctp_model::scenario::InitialControls;

    fn scenario2() -> Scenario {
        Scenario::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/scenario2.json"
        ))
        .unwrap()
    }

    /// UCAV3 of scenario 2 at 63 s under gusts (seed 2): 122 m below the
    /// tightened ceiling, climbing at 46 m/s, leveling at 1.4 deg/s.
    fn climbing(sc: &Scenario) -> Measured {
        let x = [9000.0, 20000.0, 7778.0, 298.6, 8.9f64.to_radians(), 1.0];
        let c = InitialControls {
            mu_deg: 0.0,
            n_x: 0.15,
            n_h: 0.215,
        };
        Measured::new("UCAV3", &x, &c, 5.5, sc.gravity, &sc.limits)
    }

    #[test]
    fn the_climb_stops_after_the_first_span_at_the_limits_acceleration() {
        let sc = scenario2();
        let m = climbing(&sc);
        // zero g at the least (the smooth bank rows), n_x at its lowest
        let ga = 8.9f64.to_radians();
        let lo = sc.gravity * (sc.limits.n_x[0] * ga.sin() - 1.0);
        assert!((m.accel_limits[0] - lo).abs() < 1e-12);
        let (h, t) = m.level_off();
        // by hand: the start's acceleration held over 5.5 s, then `lo`
        let (w, a0) = (m.climb, m.climb_accel);
        let (h1, w1) = (7778.0 + w * 5.5 + 0.5 * a0 * 30.25, w + a0 * 5.5);
        assert!(w1 > 0.0, "still climbing after the span: {w1}");
        assert!((h - (h1 - 0.5 * w1 * w1 / lo)).abs() < 1e-9, "{h}");
        assert!((t - (5.5 - w1 / lo)).abs() < 1e-12);
        assert!(h > 7900.0, "carried past the tightened ceiling: {h}");
        // a dive stops the same way, below
        let mut d = m.clone();
        d.climb = -d.climb;
        d.climb_accel = 10.0;
        let (hd, td) = d.level_off();
        assert!((hd - (7778.0 - 0.5 * m.climb.powi(2) / 10.0)).abs() < 1e-9);
        assert!((td - m.climb / 10.0).abs() < 1e-12);
    }

    #[test]
    fn a_climb_past_the_ceiling_relaxes_it_then_ramps_it_back_for_each_aircraft() {
        let base = scenario2();
        let margin = PlanMargin {
            distance_m: 100.0,
            speed_mps: 0.0,
        };
        let tight = margin.tighten(&base);
        let mut sc = tight.clone();
        let level = climbing(&base);
        let mut cruise = level.clone();
        cruise.name = "UCAV1".into();
        cruise.position = [3000.0, 3000.0, 5000.0];
        cruise.climb = 0.0;
        let notes = relax(&mut sc, &base, &margin, &[level.clone(), cruise]);
        let (need, _) = level.level_off();
        assert_eq!(sc.limits.h[1], need + 50.0);
        assert_eq!(sc.limits.h[0], tight.limits.h[0]);
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(notes[0].starts_with("UCAV3 h_max 7900 ->"), "{}", notes[0]);
        let ramps: Vec<_> = sc
            .terms
            .iter()
            .filter(|t| t.name.starts_with(RAMP))
            .collect();
        assert_eq!(ramps.len(), 2);
        // UCAV3's ceiling comes back to 7900 m; UCAV1 keeps it throughout
        assert_eq!(
            ramps[0].vehicles.as_deref(),
            Some(&["UCAV3".to_string()][..])
        );
        assert_eq!(ramps[0].upper, Some(7900.0));
        assert!((ramps[0].constants["e"] - (need + 50.0 - 7900.0)).abs() < 1e-9);
        assert_eq!(ramps[1].expr, "h");
        sc.validate().expect("a valid mission");
        restore(&mut sc, &tight);
        assert_eq!(sc, tight);
    }
}
