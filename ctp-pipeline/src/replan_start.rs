//! A re-plan's warm start moved out of the pop-up obstacles.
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

use ctp_model::Trajectory;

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
