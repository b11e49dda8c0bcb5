//! A re-plan's start: a measured state put on the limits it lies beyond
//! ([`onto_limits`]), and the warm start moved out of the pop-up
//! obstacles ([`clear_of`]).
//!
//! A measured state (a `measured_state` event, the closed loop's
//! measurements) outside a limit of Table 1 or the area lies outside the
//! feasible set of every re-plan: the initial conditions Phi_0 (eq 24) fix
//! it and the path rows forbid it at t = at. It is put **on** the limit,
//! its rate turned so that it does not point out of it (at v_max, `n_x <=
//! sin gamma`: v' <= 0 by eq 14; at h_max, gamma <= 0 and `n_h cos mu <=
//! cos gamma`: h'' <= 0 at gamma = 0; the same at the lower bounds), and
//! every value moved is named.
//!
//! The parent's remainder ([`crate::replan::remainder`]) flies through a
//! threat or no-fly zone that popped up in its path. Started there, the
//! first solve's linearization of the new rows can be inconsistent with
//! the others (inside a hemisphere, the way out along the gradient fights
//! the dynamics and the other rows), and the SQP takes elastic QPs until
//! the path is outside, most of a re-plan's iterations when the obstacle
//! lies across the path.
//! The start is therefore deformed before the solve: each free control
//! point (not the first or last three, which hold the junction and the
//! terminal state) inside an obstacle grown by [`CLEARANCE`] keeps its
//! along-track coordinate and altitude and moves sideways, off the line of
//! the path, to the grown obstacle's boundary; all of an obstacle's points
//! go to one side, the side most of them are on already, and their
//! neighbours follow by a share of the move ([`BLEND`]) so that the path
//! bends around the obstacle instead of kinking. A B-spline lies in the
//! convex hull of its control points, so the curve follows them (up to the
//! chords between them, which the solve moves out). This is a start only:
//! the solve, the refinement and the check are those of any re-plan (the
//! measured effect: docs/replanning.md).

use ctp_model::scenario::{InitialControls, Scenario};
use ctp_model::Trajectory;

/// The start of an aircraft in a re-plan: position (m), airspeed (m/s),
/// flight-path angle (degrees) and controls.
#[derive(Clone, Debug, PartialEq)]
pub struct Start {
    /// `[x, y, h]`, m.
    pub position: [f64; 3],
    /// m/s.
    pub speed: f64,
    /// Degrees.
    pub gamma_deg: f64,
    /// mu (degrees), n_x, n_h.
    pub controls: InitialControls,
}

/// Put the start `s` of aircraft `name` on the area and the limits of `sc`
/// that it lies beyond (see the module); returns one note per value moved,
/// e.g. `UCAV2 airspeed 300.597 m/s put on the limit 300 m/s` and `UCAV2
/// n_x 0.1500 -> 0.1244`. A non-finite value is left for the scenario's
/// validation to name.
pub fn onto_limits(sc: &Scenario, name: &str, s: &mut Start) -> Vec<String> {
    let l = &sc.limits;
    let mut notes = Vec::new();
    let put = |notes: &mut Vec<String>, what: &str, x: &mut f64, [lo, hi]: [f64; 2], unit: &str| {
        let to = if *x < lo { lo } else { hi };
        if *x < lo || *x > hi {
            notes.push(format!(
                "{name} {what} {:.3} {unit} put on the limit {to} {unit}",
                *x
            ));
            *x = to;
        }
    };
    put(&mut notes, "x", &mut s.position[0], sc.area.x, "m");
    put(&mut notes, "y", &mut s.position[1], sc.area.y, "m");
    put(&mut notes, "gamma", &mut s.gamma_deg, l.gamma_deg, "deg");
    let planned = s.controls.clone();
    let c = &mut s.controls;
    put(&mut notes, "mu", &mut c.mu_deg, l.mu_deg, "deg");
    let h = s.position[2];
    put(&mut notes, "altitude", &mut s.position[2], l.h, "m");
    let ga = s.gamma_deg.to_radians();
    let cos_mu = c.mu_rad().cos();
    // at a bound of h: the climb (dive) stopped, and h'' = g (n_h cos mu
    // cos gamma - 1) + ... turned inwards at gamma = 0
    let ga = if h > l.h[1] || h < l.h[0] {
        let up = h > l.h[1];
        if (up && ga > 0.0) || (!up && ga < 0.0) {
            notes.push(format!("{name} gamma {:.3} -> 0 deg", s.gamma_deg));
            s.gamma_deg = 0.0;
        }
        let ga = s.gamma_deg.to_radians();
        if cos_mu > 0.0 {
            let level = ga.cos() / cos_mu;
            c.n_h = if up {
                c.n_h.min(level).max(l.n_h[0])
            } else {
                c.n_h.max(level).min(l.n_h[1])
            };
        }
        ga
    } else {
        ga
    };
    let v = s.speed;
    put(&mut notes, "airspeed", &mut s.speed, l.v, "m/s");
    if v > l.v[1] {
        c.n_x = c.n_x.min(ga.sin()).max(l.n_x[0]);
    } else if v < l.v[0] {
        c.n_x = c.n_x.max(ga.sin()).min(l.n_x[1]);
    }
    let (nx, nh) = (c.n_x, c.n_h);
    put(&mut notes, "n_x", &mut c.n_x, l.n_x, "g");
    put(&mut notes, "n_h", &mut c.n_h, l.n_h, "g");
    if nx == c.n_x && c.n_x != planned.n_x {
        notes.push(format!("{name} n_x {:.4} -> {:.4}", planned.n_x, c.n_x));
    }
    if nh == c.n_h && c.n_h != planned.n_h {
        notes.push(format!("{name} n_h {:.4} -> {:.4}", planned.n_h, c.n_h));
    }
    notes
}

/// A pop-up obstacle of a re-plan: a hemisphere of a threat (eq 4,
/// `cylinder: false`) or a vertical cylinder of a no-fly zone (eq 5).
#[derive(Clone, Debug, PartialEq)]
pub struct PopUp {
    /// Centre `[x, y, h]`, m (`h` unused for a cylinder).
    pub center: [f64; 3],
    /// Radius, m.
    pub radius: f64,
    /// A no-fly zone's cylinder rather than a threat's hemisphere.
    pub cylinder: bool,
}

/// How far beyond an obstacle the start's control points go, relative to
/// its radius.
pub const CLEARANCE: f64 = 0.02;

/// The share of a point's sideways move that its first and second
/// neighbours on either side take (at least; their own move when larger).
pub const BLEND: [f64; 2] = [0.6, 0.25];

/// Move the free control points of `t` out of each of `obstacles` (see the
/// module); returns how many moved.
pub fn clear_of(t: &mut Trajectory, obstacles: &[PopUp]) -> usize {
    let cps = &mut t.spline.control_points;
    let m = cps.len();
    if m < 7 {
        return 0;
    }
    let mut moved = 0;
    for ob in obstacles {
        let r = ob.radius * (1.0 + CLEARANCE);
        let height = |p: &[f64; 3]| {
            if ob.cylinder {
                0.0
            } else {
                p[2] - ob.center[2]
            }
        };
        let inside: Vec<usize> = (3..m - 3)
            .filter(|&i| {
                let p = &cps[i];
                let (dx, dy) = (p[0] - ob.center[0], p[1] - ob.center[1]);
                dx * dx + dy * dy + height(p).powi(2) < r * r
            })
            .collect();
        let (Some(&first), Some(&last)) = (inside.first(), inside.last()) else {
            continue;
        };
        // the path's horizontal direction across the obstacle
        let (a, b) = (cps[first - 1], cps[last + 1]);
        let (mut dx, mut dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        if len < 1e-9 {
            continue;
        }
        dx /= len;
        dy /= len;
        let (nx, ny) = (-dy, dx);
        let lateral = |p: &[f64; 3]| (p[0] - ob.center[0]) * nx + (p[1] - ob.center[1]) * ny;
        let side = if inside.iter().map(|&i| lateral(&cps[i])).sum::<f64>() < 0.0 {
            -1.0
        } else {
            1.0
        };
        // the sideways move of each point inside, then spread to its
        // neighbours (weights BLEND) so that the path bends, not kinks
        let mut shift = vec![0.0f64; m];
        for &i in &inside {
            let p = cps[i];
            let along = (p[0] - ob.center[0]) * dx + (p[1] - ob.center[1]) * dy;
            let need = r * r - height(&p).powi(2) - along * along;
            let s = lateral(&p);
            if need > 0.0 && s * side < need.sqrt() {
                shift[i] = side * need.sqrt() - s;
            }
        }
        let own = shift.clone();
        for (i, &d) in own.iter().enumerate() {
            for (k, w) in BLEND.iter().enumerate() {
                for j in [i.wrapping_sub(k + 1), i + k + 1] {
                    if (3..m - 3).contains(&j) && (w * d).abs() > shift[j].abs() {
                        shift[j] = w * d;
                    }
                }
            }
        }
        for (i, &d) in shift.iter().enumerate() {
            if d != 0.0 {
                cps[i][0] += d * nx;
                cps[i][1] += d * ny;
                moved += 1;
            }
        }
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctp_model::bspline::Spline;

    #[test]
    fn points_inside_go_to_one_side_and_the_ends_stay() {
        // a straight line along x at 1000 m, over a threat of 3000 m at x = 5000
        let m = 12;
        let taus: Vec<f64> = (0..100).map(|i| i as f64 / 99.0).collect();
        let pts: Vec<[f64; 3]> = taus.iter().map(|&u| [10000.0 * u, 10.0, 1000.0]).collect();
        let mut t = Trajectory {
            name: "A".into(),
            duration: 100.0,
            spline: Spline::fit(&taus, &pts, m),
        };
        let before = t.spline.control_points.clone();
        let ob = PopUp {
            center: [5000.0, 0.0, 0.0],
            radius: 3000.0,
            cylinder: false,
        };
        let moved = clear_of(&mut t, std::slice::from_ref(&ob));
        assert!(moved > 0);
        let cps = &t.spline.control_points;
        for i in (0..3).chain(m - 3..m) {
            assert_eq!(cps[i], before[i]);
        }
        let r = ob.radius * (1.0 + CLEARANCE);
        for p in &cps[3..m - 3] {
            let d = ((p[0] - 5000.0).powi(2) + p[1].powi(2) + p[2].powi(2)).sqrt();
            assert!(d >= r - 1e-6, "{p:?} at {d}");
            // the side the line was on (y = +10)
            assert!(p[1] >= 0.0);
        }
        for (p, q) in cps.iter().zip(&before) {
            assert_eq!(p[2], q[2]);
        }
    }
}
