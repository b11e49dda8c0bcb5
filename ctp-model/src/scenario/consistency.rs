//! Cross-checks of a scenario that passed every schema rule (MODEL.md,
//! "Scenario data"): AAR boxes inside the area, initial separation and
//! reachable arrival times.

use super::schema::Validator;
use super::{limits, Scenario, Timing};

impl Validator {
    /// Cross-checks of a scenario that passed every other rule: AAR boxes
    /// inside the area, initial separation, arrival times reachable.
    pub(super) fn consistency(&mut self, s: &Scenario) {
        let hw = s.weapon.aar_half_widths;
        let mut t_range = Vec::with_capacity(s.vehicles.len());
        for (j, v) in s.vehicles.iter().enumerate() {
            let c = s.aar_center(j);
            let p = format!("vehicles[{j}].attack_heading_deg");
            for (axis, k, range) in [("area.x", 0, s.area.x), ("area.y", 1, s.area.y)] {
                if c[k] + hw[k] < range[0] || c[k] - hw[k] > range[1] {
                    self.invalid(
                        p.clone(),
                        format!(
                            "the AAR box of {} ({:.0} +- {} m in {}, from target {} at release range {:.0} m on attack heading {} deg) lies outside {axis} [{}, {}]",
                            v.name,
                            c[k],
                            hw[k],
                            ["x", "y"][k],
                            v.target,
                            s.release_range(s.target_of(j).position[2]),
                            v.attack_heading_deg,
                            range[0],
                            range[1]
                        ),
                    );
                }
            }
            // duration bounds of Problem 4: the straight line at v_max to
            // the nearest corner of the AAR box, and 10 Gamma
            let ip = v.initial_position;
            let dist =
                ((ip[0] - c[0]).powi(2) + (ip[1] - c[1]).powi(2) + (ip[2] - c[2]).powi(2)).sqrt();
            let reach = (dist - (hw[0] * hw[0] + hw[1] * hw[1] + hw[2] * hw[2]).sqrt()).max(0.0);
            let lo = (reach / s.limits.v[1]).max(1.0);
            let hi = limits::DURATION_BOUND_GAMMAS * s.gamma(j);
            t_range.push([lo, hi]);
            for (k, u) in s.vehicles.iter().enumerate().take(j) {
                let q = u.initial_position;
                let d = ((ip[0] - q[0]).powi(2) + (ip[1] - q[1]).powi(2) + (ip[2] - q[2]).powi(2))
                    .sqrt();
                if d < s.safety_radius {
                    self.invalid(
                        format!("vehicles[{j}].initial_position"),
                        format!(
                            "{} starts {d:.1} m from {} (vehicles[{k}]), closer than safety_radius {} m",
                            v.name, u.name, s.safety_radius
                        ),
                    );
                }
            }
        }
        let fmt = |r: [f64; 2]| format!("[{:.1}, {:.1}] s", r[0], r[1]);
        match &s.timing {
            Timing::Simultaneous => {
                let lo = t_range.iter().map(|r| r[0]).fold(f64::MIN, f64::max);
                let hi = t_range.iter().map(|r| r[1]).fold(f64::MAX, f64::min);
                if lo > hi {
                    let jl = t_range.iter().position(|r| r[0] == lo).unwrap_or(0);
                    let jh = t_range.iter().position(|r| r[1] == hi).unwrap_or(0);
                    self.invalid(
                        "timing.kind",
                        format!(
                            "simultaneous arrival is impossible: {} needs at least {lo:.1} s, {} may take at most {hi:.1} s ({} Gamma)",
                            s.vehicles[jl].name,
                            s.vehicles[jh].name,
                            limits::DURATION_BOUND_GAMMAS
                        ),
                    );
                }
            }
            Timing::Sequence {
                interval_s, tight, ..
            } => {
                let order = s.arrival_order();
                let mut r = t_range[order[0]];
                for w in order.windows(2) {
                    let b = t_range[w[1]];
                    let shifted = if *tight {
                        [r[0] + interval_s, r[1] + interval_s]
                    } else {
                        [r[0] + interval_s, f64::INFINITY]
                    };
                    let next = [shifted[0].max(b[0]), shifted[1].min(b[1])];
                    if next[0] > next[1] {
                        self.invalid(
                            "timing.interval_s",
                            format!(
                                "{interval_s} s cannot be met: {} would arrive within {} after {}, but its duration is bounded to {} (at most {} Gamma)",
                                s.vehicles[w[1]].name,
                                fmt(shifted),
                                s.vehicles[w[0]].name,
                                fmt(b),
                                limits::DURATION_BOUND_GAMMAS
                            ),
                        );
                        return;
                    }
                    r = next;
                }
            }
        }
    }
}
