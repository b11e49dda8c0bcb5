//! Static checks: what the fixed initial and terminal data alone make
//! impossible, found before any solve.
//!
//! The state at tau = 0 is fixed by the initial conditions (Phi_0, eq 24:
//! position, speed, flight-path angle, heading and controls), and tau = 0
//! is a point of every path term's grid, so a path row that the start
//! violates can never hold: every path term (built-in, Rust or
//! expression) is evaluated there. At tau = 1 the release point lies in the
//! AAR box (eq 6), which is also a path point: a box wholly inside a no-fly
//! zone or threat, wholly outside the area, or with its altitude or the
//! release speed or angle window outside the flight envelope cannot be
//! reached; an obstacle that every approach to the box along the release
//! heading crosses within the minimum turn radius cannot be avoided
//! ([`crate::approach`]).

use crate::declare::{Kind, TermSet, VehicleAt};
use crate::mission::Mission;

pub use crate::impossible::Impossible;

/// The fixed start of vehicle `j` as a state (duration unknown: NaN; rows
/// that read it are not judged).
pub fn start_state(m: &Mission, j: usize) -> VehicleAt<f64> {
    let v = &m.vehicles[j];
    let x = [v.ip[0], v.ip[1], v.ip[2], v.speed, v.gamma, v.heading];
    let u = [v.controls.a, v.controls.n_x, v.controls.b];
    let mut s = VehicleAt::from_node(&x, &u, f64::NAN, 0.0, m.g);
    s.t = 0.0;
    s
}

/// Every impossibility of `terms` on `m` that the fixed data show, in
/// vehicle and term order; `tol` is the tolerance on a row (scaled units,
/// the check's).
pub fn static_check(m: &Mission, terms: &TermSet, tol: f64) -> Vec<Impossible> {
    let mut out = Vec::new();
    let mut vals = Vec::new();
    for (j, v) in m.vehicles.iter().enumerate() {
        let s = start_state(m, j);
        for term in terms
            .vehicle
            .iter()
            .filter(|t| t.kind() == Kind::Path && t.applies(j))
        {
            term.values(j, &s, &mut vals);
            for (r, &x) in term.rows(j).iter().zip(&vals) {
                // a row reading the unknown duration is not judged here
                if x.is_finite() && r.violation(x) > tol {
                    out.push(Impossible {
                        term: term.name().to_string(),
                        vehicle: v.name.clone(),
                        message: format!(
                            "the fixed start gives {} = {x:.6} {}, outside [{}, {}]",
                            r.name, r.unit, r.lo, r.hi
                        ),
                    });
                }
            }
        }
        let terminal = terminal_checks(m, j);
        if terminal.is_empty() {
            out.extend(crate::approach::approach_check(m, j));
        }
        out.extend(terminal);
    }
    out
}

/// The corners of vehicle `j`'s AAR box.
fn box_corners(m: &Mission, j: usize) -> Vec<[f64; 3]> {
    let c = m.vehicles[j].aar_center;
    let w = m.release.half_widths;
    let mut out = Vec::with_capacity(8);
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sh in [-1.0, 1.0] {
                out.push([c[0] + sx * w[0], c[1] + sy * w[1], c[2] + sh * w[2]]);
            }
        }
    }
    out
}

/// What the AAR box and the release windows of vehicle `j` make
/// impossible.
fn terminal_checks(m: &Mission, j: usize) -> Vec<Impossible> {
    let v = &m.vehicles[j];
    let corners = box_corners(m, j);
    let mut out = Vec::new();
    let mut say = |term: &str, message: String| {
        out.push(Impossible {
            term: term.into(),
            vehicle: v.name.clone(),
            message,
        })
    };
    let c = v.aar_center;
    let w = m.release.half_widths;
    let aar = format!(
        "the AAR box (centre ({:.0}, {:.0}, {:.0}) m, half-widths ({}, {}, {}) m)",
        c[0], c[1], c[2], w[0], w[1], w[2]
    );
    // a convex obstacle holds the box when it holds every corner
    for z in &m.no_fly_zones {
        if corners
            .iter()
            .all(|p| (p[0] - z.center[0]).hypot(p[1] - z.center[1]) < z.radius)
        {
            say(
                &format!("nofly.{}", z.name),
                format!(
                    "{aar} lies inside the no-fly zone (centre ({:.0}, {:.0}) m, radius {} m): the release point cannot be reached",
                    z.center[0], z.center[1], z.radius
                ),
            );
        }
    }
    for t in &m.threats {
        if corners
            .iter()
            .all(|p| crate::problems::dist3(p, &t.center) < t.radius)
        {
            say(
                &format!("threat.{}", t.name),
                format!(
                    "{aar} lies inside the threat (centre ({:.0}, {:.0}, {:.0}) m, radius {} m): the release point cannot be reached",
                    t.center[0], t.center[1], t.center[2], t.radius
                ),
            );
        }
    }
    let [ax, ay] = m.area;
    for (i, (axis, r)) in [("x", ax), ("y", ay)].into_iter().enumerate() {
        if c[i] + w[i] < r[0] || c[i] - w[i] > r[1] {
            say(
                "area",
                format!(
                    "{aar} lies outside the area's {axis} range [{}, {}] m",
                    r[0], r[1]
                ),
            );
        }
    }
    let disjoint = |lo: f64, hi: f64, r: [f64; 2]| hi < r[0] || lo > r[1];
    let l = &m.limits;
    if disjoint(c[2] - w[2], c[2] + w[2], l.h) {
        say(
            "envelope",
            format!(
                "{aar} lies outside the altitude limits [{}, {}] m",
                l.h[0], l.h[1]
            ),
        );
    }
    let rel = &m.release;
    if disjoint(rel.speed - rel.tol_speed, rel.speed + rel.tol_speed, l.v) {
        say(
            "envelope",
            format!(
                "the release speed window {} +- {} m/s lies outside the speed limits [{}, {}] m/s",
                rel.speed, rel.tol_speed, l.v[0], l.v[1]
            ),
        );
    }
    if disjoint(
        rel.gamma - rel.tol_gamma,
        rel.gamma + rel.tol_gamma,
        l.gamma,
    ) {
        say(
            "envelope",
            format!(
                "the release flight-path angle window {:.2} +- {:.2} deg lies outside the limits [{:.2}, {:.2}] deg",
                rel.gamma.to_degrees(),
                rel.tol_gamma.to_degrees(),
                l.gamma[0].to_degrees(),
                l.gamma[1].to_degrees()
            ),
        );
    }
    out
}
