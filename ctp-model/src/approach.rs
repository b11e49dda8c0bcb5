//! The approach to the release point: a static test that an obstacle
//! behind the AAR box, on the release heading, cannot be avoided within
//! the aircraft's turn radius.
//!
//! At release (tau = 1) the aircraft is in the AAR box, flies at
//! `v_r +- tol_v` with flight-path angle `gamma_r +- tol_gamma`, and heads
//! at the target within `tol_psi` (eq 6, section 2.1). Its path is a C^2
//! curve whose curvature is the normal acceleration over v^2. From eqs
//! (14)-(15), `v gamma_dot = g (n_h cos mu - cos gamma)` and
//! `v cos gamma psi_dot = g n_h sin mu`, so with the bank limits inside
//! (-90, 90) deg (cos mu >= 0) the normal acceleration is at most
//! `g sqrt(n_max^2 + 1)` (and `g (n_max + 1)` otherwise): the curvature at
//! speed v is at most `K(v) = g N / v^2` — the minimum turn radius
//! `v^2 / (g N)`, a little below the level-turn `v^2 / (g sqrt(n^2 - 1))`
//! because climbing and diving turns are allowed. Along the path
//! `d(v^2)/ds = 2 g (n_x - sin gamma) <= 2 c` with `c = g (n_x,max - sin
//! gamma_min)`, so at arc length s before release `v^2 >= v_r,min^2 - 2 c
//! s` (and `v >= v_min`): the curvature bound grows with s.
//!
//! Lemma (the horn). Let the heading bound be `Theta(s) = int_0^s K`. While
//! `Theta < pi/2`, the depth `a = (p - rho(s)) . u` behind the release
//! point p along the release direction u grows with s (`da/ds >= cos
//! Theta`), so the path is a graph over a, and its distance from the axis
//! at depth a is at most `w(a)`, the distance of the extremal curve (the one
//! that turns at the bound from the start) at that depth:
//! `dl/da = tan(angle) <= tan Theta(s_ext(a))`, whose integral is the
//! extremal's lateral offset. (For a constant radius R this is the pair of
//! tangent circles, `w(a) = R - sqrt(R^2 - a^2)`.) So a path that starts
//! farther from p than `a + w(a)` crosses the plane at depth a within
//! `w(a)` of the axis, and a convex obstacle that holds the whole disk of
//! radius w(a) there is crossed by every admissible approach.
//!
//! The release point and direction are not known: the AAR box is split
//! into cells (depth-first, halving the longest side), and a cell is
//! blocked when, for its centre `p_c`, half-diagonal `r_c` and the largest
//! angle `theta_c` between an admissible release direction and the centre's
//! direction `u_c`, some depth a has the ball of radius `r_c + a theta_c +
//! w(a)` about `p_c - a u_c` inside one obstacle (with a margin of 1 m).
//! The mission is impossible when every cell is blocked; a cell that is
//! not blocked at the smallest size ends the test without a verdict, so the
//! test is a necessary condition of feasibility and never refuses a mission
//! that can be flown. The extremal is integrated with the curvature bound at
//! the right end of each step, which over-estimates w.

use crate::impossible::Impossible;
use crate::mission::Mission;

/// Margin on obstacles, on the box and on the angles (m, rad).
const MARGIN_M: f64 = 1.0;
const MARGIN_RAD: f64 = 1e-4;
/// Cells smaller than this half-diagonal are not split (m).
const MIN_CELL_M: f64 = 2.0;
/// At most this many cells are tested per vehicle.
const MAX_CELLS: usize = 20_000;
/// Depths are tested every this many integration steps.
const STRIDE: usize = 8;

/// The horn of the approach: depths `a` behind the release point, with
/// upper bounds `w` on the distance from the axis there.
#[derive(Clone, Debug)]
pub struct Horn {
    /// Depth, m (increasing).
    pub a: Vec<f64>,
    /// Half-width at that depth, m.
    pub w: Vec<f64>,
    /// The minimum turn radius at the release (slowest release speed), m.
    pub r0: f64,
}

/// The curvature constant N of `K(v) = g N / v^2` and the largest speed
/// gain per arc length `c` (m/s^2) for the mission's limits (inflated by
/// the check's tolerances).
fn bounds(m: &Mission) -> (f64, f64) {
    let l = &m.limits;
    let n = l.n_h[1].max(l.n_h[0].abs()) + 1e-3;
    let level_bank =
        l.mu[0] > -std::f64::consts::FRAC_PI_2 && l.mu[1] < std::f64::consts::FRAC_PI_2;
    let big_n = if level_bank {
        (n * n + 1.0).sqrt()
    } else {
        n + 1.0
    };
    let sin_lo = l.gamma[0].max(-std::f64::consts::FRAC_PI_2).sin();
    let c = m.g * (l.n_x[1] + 1e-3 - sin_lo);
    (big_n, c.max(0.0))
}

/// The horn of mission `m` (independent of the vehicle: the release
/// windows are common).
pub fn horn(m: &Mission) -> Horn {
    let (big_n, c) = bounds(m);
    let v_lo = m.limits.v[0].max(1e-3);
    let v0 = (m.release.speed - m.release.tol_speed).max(v_lo);
    let r0 = v0 * v0 / (m.g * big_n);
    let h = r0 / 2000.0;
    let (mut s, mut theta, mut a, mut w) = (0.0, 0.0, 0.0, 0.0);
    let mut out = Horn {
        a: Vec::new(),
        w: Vec::new(),
        r0,
    };
    for step in 1.. {
        s += h;
        let v2 = (v0 * v0 - 2.0 * c * s).max(v_lo * v_lo);
        theta += h * m.g * big_n / v2;
        if theta >= std::f64::consts::FRAC_PI_2 || a > 50.0 * r0 {
            break;
        }
        a += h * theta.cos();
        w += h * theta.sin();
        if step % STRIDE == 0 {
            out.a.push(a);
            out.w.push(w);
        }
    }
    out
}

/// An axis-aligned cell of the AAR box.
#[derive(Clone, Copy, Debug)]
struct Cell {
    c: [f64; 3],
    hw: [f64; 3],
}

/// Obstacles as (name, centre, radius, horizontal only).
fn obstacles(m: &Mission) -> Vec<(String, [f64; 3], f64, bool)> {
    let mut out = Vec::new();
    for z in &m.no_fly_zones {
        let c = [z.center[0], z.center[1], 0.0];
        out.push((format!("nofly.{}", z.name), c, z.radius, true));
    }
    for t in &m.threats {
        out.push((format!("threat.{}", t.name), t.center, t.radius, false));
    }
    out
}

/// The obstacle that blocks every approach from `cell` of vehicle `j`, if
/// the horn shows one.
fn blocked(
    m: &Mission,
    j: usize,
    horn: &Horn,
    obs: &[(String, [f64; 3], f64, bool)],
    cell: &Cell,
) -> Option<(usize, f64)> {
    let v = &m.vehicles[j];
    let p = cell.c;
    let r_c = cell.hw.iter().map(|x| x * x).sum::<f64>().sqrt();
    let r_h = cell.hw[0].hypot(cell.hw[1]);
    let d_h = (v.target[0] - p[0]).hypot(v.target[1] - p[1]);
    if r_h >= d_h {
        return None;
    }
    let rel = &m.release;
    let psi = (v.target[1] - p[1]).atan2(v.target[0] - p[0]);
    let theta = rel.tol_heading + (r_h / d_h).asin() + rel.tol_gamma + 2.0 * MARGIN_RAD;
    let g = rel.gamma;
    let u = [g.cos() * psi.cos(), g.cos() * psi.sin(), g.sin()];
    let ip_far = crate::geometry::dist3(&v.ip, &p) - r_c;
    for (&a, &w) in horn.a.iter().zip(&horn.w) {
        if ip_far <= a + w + MARGIN_M {
            return None;
        }
        let q = [p[0] - a * u[0], p[1] - a * u[1], p[2] - a * u[2]];
        let rho = r_c + a * theta + w + MARGIN_M;
        for (k, (_, c, radius, flat)) in obs.iter().enumerate() {
            let d = if *flat {
                (q[0] - c[0]).hypot(q[1] - c[1])
            } else {
                crate::geometry::dist3(&q, c)
            };
            if d + rho <= radius - MARGIN_M {
                return Some((k, a));
            }
        }
    }
    None
}

/// The impossible approach of vehicle `j`, if every release point and
/// direction is blocked.
pub fn approach_check(m: &Mission, j: usize) -> Option<Impossible> {
    let obs = obstacles(m);
    if obs.is_empty() {
        return None;
    }
    let horn = horn(m);
    let v = &m.vehicles[j];
    let hw = m.release.half_widths.map(|x| x + MARGIN_M);
    let mut stack = vec![Cell {
        c: v.aar_center,
        hw,
    }];
    let mut hits = vec![0usize; obs.len()];
    let mut deepest: f64 = 0.0;
    let mut cells = 0;
    while let Some(cell) = stack.pop() {
        cells += 1;
        if cells > MAX_CELLS {
            return None;
        }
        if let Some((k, a)) = blocked(m, j, &horn, &obs, &cell) {
            hits[k] += 1;
            deepest = deepest.max(a);
            continue;
        }
        let r_c = cell.hw.iter().map(|x| x * x).sum::<f64>().sqrt();
        if r_c < MIN_CELL_M {
            return None;
        }
        let (i, _) = cell
            .hw
            .iter()
            .enumerate()
            .fold((0, 0.0), |b, (i, &x)| if x > b.1 { (i, x) } else { b });
        for s in [-0.5, 0.5] {
            let mut c = cell;
            c.hw[i] *= 0.5;
            c.c[i] += s * cell.hw[i];
            stack.push(c);
        }
    }
    let names: Vec<String> = obs
        .iter()
        .zip(&hits)
        .filter(|(_, &n)| n > 0)
        .map(|(o, _)| o.0.clone())
        .collect();
    let described: Vec<String> = obs
        .iter()
        .zip(&hits)
        .filter(|(_, &n)| n > 0)
        .map(|((name, c, r, flat), _)| {
            if *flat {
                format!("{name} (centre ({:.0}, {:.0}) m, radius {r} m)", c[0], c[1])
            } else {
                format!(
                    "{name} (centre ({:.0}, {:.0}, {:.0}) m, radius {r} m)",
                    c[0], c[1], c[2]
                )
            }
        })
        .collect();
    let rel = &m.release;
    Some(Impossible {
        term: names.join(", "),
        vehicle: v.name.clone(),
        message: format!(
            "the release point in the AAR box (centre ({:.0}, {:.0}, {:.0}) m) must be reached heading at the target {} within {:.2} deg (terminal.heading); at the release speed >= {} m/s the minimum turn radius is {:.0} m, and every such approach passes through {} at most {:.0} m before the release point",
            v.aar_center[0],
            v.aar_center[1],
            v.aar_center[2],
            v.target_name,
            rel.tol_heading.to_degrees(),
            (rel.speed - rel.tol_speed).max(m.limits.v[0]),
            horn.r0,
            described.join(" or "),
            deepest
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{NoFlyZone, Threat};

    fn scenario1() -> Mission {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/scenario1.json");
        Mission::from_scenario(&crate::scenario::Scenario::load(path).unwrap())
    }

    /// A point `back` m behind vehicle 0's AAR centre on its attack
    /// direction (horizontal), `side` m to its left.
    fn behind(m: &Mission, back: f64, side: f64) -> [f64; 2] {
        let v = &m.vehicles[0];
        let a = v.aar_center;
        let psi = (v.target[1] - a[1]).atan2(v.target[0] - a[0]);
        [
            a[0] - back * psi.cos() - side * psi.sin(),
            a[1] - back * psi.sin() + side * psi.cos(),
        ]
    }

    #[test]
    fn random_turns_within_the_curvature_bound_stay_inside_the_horn() {
        // planar paths backwards from the release point whose curvature
        // switches at random between the bounds K(s) and -K(s) and zero,
        // at the slowest speed the bound allows: the distance from the
        // axis at each depth of the horn is at most its w
        let m = scenario1();
        let h = horn(&m);
        let (big_n, c) = bounds(&m);
        let v0 = m.release.speed - m.release.tol_speed;
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        };
        for _ in 0..200 {
            let (mut s, mut th, mut a, mut l) = (0.0, 0.0f64, 0.0, 0.0f64);
            let mut k = 0;
            let mut sign = 1.0;
            let ds = 0.05;
            while th.abs() < 1.4 && k < h.a.len() {
                if next() < 0.002 {
                    sign = [-1.0, 0.0, 1.0][(next() * 3.0) as usize % 3];
                }
                let v2 = (v0 * v0 - 2.0 * c * s).max(m.limits.v[0].powi(2));
                th += sign * ds * m.g * big_n / v2;
                a += ds * th.cos();
                l += ds * th.sin();
                s += ds;
                while k < h.a.len() && h.a[k] <= a {
                    // the path is past depth h.a[k]: its offset there was
                    // at most the current |l| only if it grows; check at
                    // the crossing itself
                    assert!(l.abs() <= h.w[k] + 1e-6 + ds, "a {a} l {l} w {}", h.w[k]);
                    k += 1;
                }
            }
        }
        // the constant-radius circles are inside the horn (the speed bound
        // only shrinks the radius behind the release point)
        for (&a, &w) in h.a.iter().zip(&h.w) {
            if a < h.r0 {
                assert!(w >= h.r0 - (h.r0 * h.r0 - a * a).sqrt() - 1e-9);
            }
        }
    }

    #[test]
    fn an_obstacle_on_the_approach_is_found_and_one_beside_it_is_not() {
        let base = scenario1();
        let zone = |back: f64, side: f64, radius: f64| {
            let mut m = base.clone();
            m.no_fly_zones.push(NoFlyZone {
                name: "Z".into(),
                center: behind(&m, back + radius, side),
                radius,
            });
            approach_check(&m, 0)
        };
        // the rim at the AAR centre, the heading out of the zone
        let x = zone(0.0, 0.0, 2000.0).expect("impossible");
        assert_eq!(x.term, "nofly.Z");
        assert_eq!(x.vehicle, "UCAV1");
        // the rim 100 m in front of the centre: the box reaches inside
        assert!(zone(-100.0, 0.0, 2000.0).is_some());
        // the rim 2 km behind the box: room to turn
        assert!(zone(2000.0, 0.0, 2000.0).is_none());
        // beside the approach line
        assert!(zone(0.0, 2300.0, 2000.0).is_none());
        // a threat whose dome holds the approach at release altitude (the
        // box's outer corners outside it)
        let mut m = base.clone();
        let r = 6000.0;
        let h = m.vehicles[0].aar_center[2];
        let c = behind(&m, (r * r - h * h).sqrt() - 150.0, 0.0);
        m.threats.push(Threat {
            name: "D".into(),
            center: [c[0], c[1], 0.0],
            radius: r,
        });
        let x = approach_check(&m, 0).expect("impossible");
        assert_eq!(x.term, "threat.D");
    }
}
