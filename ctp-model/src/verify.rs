//! Independent verification of a solution: every constraint on a grid finer
//! than the collocation grid, separation on a fine common-time grid, the
//! boundary and timing conditions, the objective recomputed, and the forward
//! integration of eqs (14)-(15) with the recovered controls.
//!
//! Nothing here uses the NLP rows: it evaluates the mission's definitions in
//! plain `f64` from the trajectories alone, so it can check files that ctp
//! did not write.

use crate::flatness::{rk4_step, Controls, State};
use crate::mission::{Mission, Timing};
use crate::problems::{dist3, Problem1, Trajectory};
use crate::scaling::{KM, SPEED, TIME};
use crate::terms::{damage_probability, prd};
use serde::{Deserialize, Serialize};

/// One checked condition that failed (or the worst of its kind).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// Constraint name, as in the NLP (`UCAV2.n_h[tau=0.4150]`).
    pub name: String,
    /// Violation in the NLP's scaled units (km, 100 m/s, rad, g).
    pub scaled: f64,
    /// The same for people: value, bound and unit.
    pub detail: String,
}

/// Per-vehicle figures (MODEL.md's figures table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleFigures {
    /// Name.
    pub name: String,
    /// Arrival time T, s.
    pub arrival_s: f64,
    /// Gamma, s.
    pub gamma_s: f64,
    /// Mean detection probability J_prd (trapezoid on the collocation grid).
    pub mean_detection: f64,
    /// Damage probability 1 - J_dest.
    pub damage: f64,
    /// Largest forward-integration position deviation, m.
    pub integration_deviation_m: f64,
}

/// The full report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    /// Fine-grid factor used (20).
    pub refinement: usize,
    /// Collocation intervals of the objective's trapezoid rule.
    pub collocation_intervals: usize,
    /// Objective J recomputed.
    pub objective: f64,
    /// Figures per vehicle.
    pub vehicles: Vec<VehicleFigures>,
    /// Minimum pairwise separation on the fine common-time grid, m.
    pub min_separation_m: f64,
    /// Largest violation over everything checked (scaled units).
    pub max_violation: f64,
    /// Largest forward-integration deviation, m.
    pub max_integration_deviation_m: f64,
    /// Every violated condition above the tolerance, worst first.
    pub violations: Vec<Violation>,
    /// Tolerance used for `violations` and `holds` (scaled units).
    pub tolerance: f64,
    /// Integration tolerance, m.
    pub integration_tolerance_m: f64,
}

impl CheckReport {
    /// Everything within tolerance.
    pub fn holds(&self) -> bool {
        self.max_violation <= self.tolerance
            && self.max_integration_deviation_m <= self.integration_tolerance_m
            && self.objective.is_finite()
    }
}

/// Options for [`check`].
#[derive(Clone, Debug)]
pub struct CheckOptions {
    /// Fine grid = `refinement * N_c` intervals (MODEL.md: 20).
    pub refinement: usize,
    /// Collocation intervals for the objective's trapezoid (the scenario's).
    pub collocation_intervals: usize,
    /// Tolerance on violations, scaled units.
    pub tolerance: f64,
    /// RK4 step for the forward integration, s.
    pub integration_step_s: f64,
    /// Allowed forward-integration deviation, m.
    pub integration_tolerance_m: f64,
}

impl CheckOptions {
    /// Defaults for a mission: 20x fine grid, tolerance 1e-5 scaled
    /// (1 cm, 1 mm/s, 1e-5 rad, 1e-5 g), RK4 step 0.01 s, 1 m.
    pub fn for_mission(m: &Mission) -> Self {
        Self {
            refinement: 20,
            collocation_intervals: m.discretization.collocation_intervals,
            tolerance: 1e-5,
            integration_step_s: 0.01,
            integration_tolerance_m: 1.0,
        }
    }
}

struct Acc {
    tol: f64,
    max: f64,
    list: Vec<Violation>,
}

impl Acc {
    /// Record `value` against [lo, hi] (scaled units).
    fn range(
        &mut self,
        name: impl FnOnce() -> String,
        value: f64,
        lo: f64,
        hi: f64,
        unit: f64,
        u: &str,
    ) {
        let v = if value.is_nan() {
            f64::INFINITY
        } else {
            (lo - value).max(value - hi).max(0.0)
        };
        self.max = self.max.max(v);
        if v > self.tol {
            self.list.push(Violation {
                name: name(),
                scaled: v,
                detail: format!(
                    "{:.6} {u} not in [{:.6}, {:.6}]",
                    value * unit,
                    lo * unit,
                    hi * unit
                ),
            });
        }
    }
}

/// Wrapped difference of two angles as atan2(cross, dot).
fn angle_diff(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1])
}

fn tag(tau: f64, n_c: usize) -> String {
    let k = tau * n_c as f64;
    if (k - k.round()).abs() < 1e-9 {
        format!("{}", k.round() as usize)
    } else {
        format!("tau={tau:.6}")
    }
}

/// Check `traj` (one per vehicle, in the mission's order) against `mission`.
pub fn check(mission: &Mission, traj: &[Trajectory], opt: &CheckOptions) -> CheckReport {
    let g = mission.g;
    let n_c = opt.collocation_intervals;
    let fine = opt.refinement * n_c;
    let mut acc = Acc {
        tol: opt.tolerance,
        max: 0.0,
        list: Vec::new(),
    };
    let deg = 180.0 / std::f64::consts::PI;
    let mut vehicles = Vec::new();
    let p1 = Problem1::new(mission.clone());
    for (j, (v, t)) in mission.vehicles.iter().zip(traj).enumerate() {
        let nm = &v.name;
        if !(t.duration.is_finite() && t.duration > 0.0) {
            acc.range(
                || format!("{nm}.T"),
                t.duration / TIME,
                1e-9,
                f64::INFINITY,
                TIME,
                "s",
            );
        }
        for i in 0..=fine {
            let tau = i as f64 / fine as f64;
            let tg = tag(tau, n_c);
            for r in path_rows(mission, &t.state(tau, g)) {
                acc.range(
                    || format!("{nm}.{}[{tg}]", r.name),
                    r.value,
                    r.lo,
                    r.hi,
                    r.unit,
                    r.unit_name,
                );
            }
        }
        // initial conditions
        let s0 = t.state(0.0, g);
        let d0 = t.spline.eval(0.0).d1;
        for (c, ax) in ["x", "y", "h"].iter().enumerate() {
            acc.range(
                || format!("{nm}.initial.{ax}"),
                (s0.pos[c] - v.ip[c]) / KM,
                0.0,
                0.0,
                KM,
                "m",
            );
        }
        acc.range(
            || format!("{nm}.initial.speed"),
            (s0.v - v.speed) / SPEED,
            0.0,
            0.0,
            SPEED,
            "m/s",
        );
        acc.range(
            || format!("{nm}.initial.gamma"),
            s0.gamma - v.gamma,
            0.0,
            0.0,
            deg,
            "deg",
        );
        let hd = angle_diff([d0[0], d0[1]], [v.heading.cos(), v.heading.sin()]);
        acc.range(|| format!("{nm}.initial.heading"), hd, 0.0, 0.0, deg, "deg");
        acc.range(
            || format!("{nm}.initial.n_x"),
            s0.n_x - v.controls.n_x,
            0.0,
            0.0,
            1.0,
            "g",
        );
        acc.range(
            || format!("{nm}.initial.A"),
            s0.a - v.controls.a,
            0.0,
            0.0,
            1.0,
            "g",
        );
        acc.range(
            || format!("{nm}.initial.B"),
            s0.b - v.controls.b,
            0.0,
            0.0,
            1.0,
            "g",
        );
        // terminal conditions
        let s1 = t.state(1.0, g);
        let d1 = t.spline.eval(1.0).d1;
        let r = &mission.release;
        for (c, ax) in ["x", "y", "h"].iter().enumerate() {
            let hw = r.half_widths[c] / KM;
            acc.range(
                || format!("{nm}.terminal.{ax}"),
                (s1.pos[c] - v.aar_center[c]) / KM,
                -hw,
                hw,
                KM,
                "m",
            );
        }
        acc.range(
            || format!("{nm}.terminal.speed"),
            (s1.v - r.speed) / SPEED,
            -r.tol_speed / SPEED,
            r.tol_speed / SPEED,
            SPEED,
            "m/s",
        );
        acc.range(
            || format!("{nm}.terminal.gamma"),
            s1.gamma - r.gamma,
            -r.tol_gamma,
            r.tol_gamma,
            deg,
            "deg",
        );
        let to_t = [v.target[0] - s1.pos[0], v.target[1] - s1.pos[1]];
        let he = angle_diff([d1[0], d1[1]], to_t);
        acc.range(
            || format!("{nm}.terminal.heading"),
            he,
            -r.tol_heading,
            r.tol_heading,
            deg,
            "deg",
        );
        // objective parts
        let radars = mission.radar_models();
        let mut jprd = 0.0;
        for n in 0..=n_c {
            let w = if n == 0 || n == n_c { 0.5 } else { 1.0 } / n_c as f64;
            jprd += w * prd(&t.spline.eval(n as f64 / n_c as f64).p, &radars);
        }
        let rel = [s1.pos[0], s1.pos[1], s1.pos[2], s1.v, s1.gamma, s1.psi];
        let damage = damage_probability(rel, &mission.weapon_for(j), g);
        // forward integration of eqs (14)-(15) in true time
        let mut x: State = [s0.pos[0], s0.pos[1], s0.pos[2], s0.v, s0.gamma, s0.psi];
        let ctrl = |time: f64| {
            let s = t.state((time / t.duration).min(1.0), g);
            Controls {
                a: s.a,
                n_x: s.n_x,
                b: s.b,
            }
        };
        let f = |time: f64, x: &State| p1.dynamics(x, &ctrl(time));
        let steps = (t.duration / opt.integration_step_s).ceil().max(1.0) as usize;
        let dt = t.duration / steps as f64;
        let mut dev: f64 = 0.0;
        if t.duration.is_finite() && steps < 100_000_000 {
            for k in 0..steps {
                x = rk4_step(&x, k as f64 * dt, dt, &f);
                let p = t.spline.eval((k + 1) as f64 / steps as f64).p;
                let d = dist3(&[x[0], x[1], x[2]], &p);
                dev = if d.is_nan() {
                    f64::INFINITY
                } else {
                    dev.max(d)
                };
            }
        } else {
            dev = f64::INFINITY;
        }
        vehicles.push(VehicleFigures {
            name: nm.clone(),
            arrival_s: t.duration,
            gamma_s: v.gamma_s,
            mean_detection: jprd,
            damage,
            integration_deviation_m: dev,
        });
    }
    // timing
    let names = |a: usize, b: usize| {
        format!(
            "timing[{},{}]",
            mission.vehicles[a].name, mission.vehicles[b].name
        )
    };
    match &mission.timing {
        Timing::Simultaneous => {
            for j in 1..traj.len() {
                acc.range(
                    || names(0, j),
                    (traj[j].duration - traj[0].duration) / TIME,
                    0.0,
                    0.0,
                    TIME,
                    "s",
                );
            }
        }
        Timing::Sequence {
            order,
            interval,
            tight,
        } => {
            for w in order.windows(2) {
                let d = (traj[w[1]].duration - traj[w[0]].duration) / TIME;
                let hi = if *tight {
                    interval / TIME
                } else {
                    f64::INFINITY
                };
                acc.range(|| names(w[0], w[1]), d, interval / TIME, hi, TIME, "s");
            }
        }
    }
    // separation at common true times, fine grid
    let mut min_sep = f64::INFINITY;
    for j in 0..traj.len() {
        for k in j + 1..traj.len() {
            let tmin = traj[j].duration.min(traj[k].duration);
            for i in 0..=fine {
                let time = tmin * i as f64 / fine as f64;
                let a = traj[j].spline.eval((time / traj[j].duration).min(1.0)).p;
                let b = traj[k].spline.eval((time / traj[k].duration).min(1.0)).p;
                let d = dist3(&a, &b);
                min_sep = min_sep.min(d);
                let pair = || {
                    format!(
                        "separation[{},{}][t={time:.2}s]",
                        mission.vehicles[j].name, mission.vehicles[k].name
                    )
                };
                acc.range(
                    pair,
                    d / KM,
                    mission.safety_radius / KM,
                    f64::INFINITY,
                    KM,
                    "m",
                );
            }
        }
    }
    let [wt, wr, wd] = mission.weights;
    let objective = vehicles
        .iter()
        .map(|f| wt * f.arrival_s / f.gamma_s + wr * f.mean_detection + wd * (1.0 - f.damage))
        .sum();
    acc.list
        .sort_by(|a, b| b.scaled.total_cmp(&a.scaled).then(a.name.cmp(&b.name)));
    let max_dev = vehicles
        .iter()
        .map(|v| v.integration_deviation_m)
        .fold(0.0, f64::max);
    CheckReport {
        refinement: opt.refinement,
        collocation_intervals: n_c,
        objective,
        vehicles,
        min_separation_m: min_sep,
        max_violation: acc.max,
        max_integration_deviation_m: max_dev,
        violations: acc.list,
        tolerance: opt.tolerance,
        integration_tolerance_m: opt.integration_tolerance_m,
    }
}

/// One path-constraint row at one point, scaled units.
pub struct PathRow {
    /// Row name without vehicle and index (`v`, `threat.TH1`, ...).
    pub name: String,
    /// Scaled value.
    pub value: f64,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// SI (or degree) units per scaled unit, for people.
    pub unit: f64,
    /// Unit name.
    pub unit_name: &'static str,
    /// Which term kind holds this row ([`crate::problems::kinds`]).
    pub kind: u8,
}

impl PathRow {
    /// Violation (0 when inside; infinite for NaN).
    pub fn violation(&self) -> f64 {
        if self.value.is_nan() {
            f64::INFINITY
        } else {
            (self.lo - self.value).max(self.value - self.hi).max(0.0)
        }
    }
}

/// Every path constraint of MODEL.md at one state: area, Table 1 (bank in
/// the smooth form, n_h itself), threats, no-fly zones.
pub fn path_rows(mission: &Mission, s: &crate::flatness::FlatState<f64>) -> Vec<PathRow> {
    use crate::problems::kinds;
    let lim = &mission.limits;
    let deg = 180.0 / std::f64::consts::PI;
    let inf = f64::INFINITY;
    let row =
        |name: &str, value: f64, lo: f64, hi: f64, unit: f64, unit_name: &'static str| PathRow {
            name: name.to_string(),
            value,
            lo,
            hi,
            unit,
            unit_name,
            kind: if name.starts_with("area") {
                kinds::AREA
            } else if name.starts_with("threat") {
                kinds::THREATS
            } else if name.starts_with("nofly") {
                kinds::NOFLY
            } else {
                kinds::ENVELOPE
            },
        };
    let [lo, hi] = lim.mu;
    let mut rows = vec![
        row(
            "area.x",
            s.pos[0] / KM,
            mission.area[0][0] / KM,
            mission.area[0][1] / KM,
            KM,
            "m",
        ),
        row(
            "area.y",
            s.pos[1] / KM,
            mission.area[1][0] / KM,
            mission.area[1][1] / KM,
            KM,
            "m",
        ),
        row("h", s.pos[2] / KM, lim.h[0] / KM, lim.h[1] / KM, KM, "m"),
        row(
            "v",
            s.v / SPEED,
            lim.v[0] / SPEED,
            lim.v[1] / SPEED,
            SPEED,
            "m/s",
        ),
        row("gamma", s.gamma, lim.gamma[0], lim.gamma[1], deg, "deg"),
        row(
            "mu_hi",
            s.a * hi.sin() - s.b * hi.cos(),
            0.0,
            inf,
            1.0,
            "g (A sin mu_hi - B cos mu_hi)",
        ),
        row(
            "mu_lo",
            s.b * lo.cos() - s.a * lo.sin(),
            0.0,
            inf,
            1.0,
            "g (B cos mu_lo - A sin mu_lo)",
        ),
        row("n_x", s.n_x, lim.n_x[0], lim.n_x[1], 1.0, "g"),
        row("n_h", s.n_h(), lim.n_h[0], lim.n_h[1], 1.0, "g"),
    ];
    for th in &mission.threats {
        rows.push(row(
            &format!("threat.{}", th.name),
            dist3(&s.pos, &th.center) / KM,
            th.radius / KM,
            inf,
            KM,
            "m",
        ));
    }
    for z in &mission.no_fly_zones {
        let d = ((s.pos[0] - z.center[0]).powi(2) + (s.pos[1] - z.center[1]).powi(2)).sqrt();
        rows.push(row(
            &format!("nofly.{}", z.name),
            d / KM,
            z.radius / KM,
            inf,
            KM,
            "m",
        ));
    }
    rows
}

/// For refinement: per vehicle, the points of the grid `i / fine` to add
/// as `(tau, kinds)`: for each term kind, the worst point of every run of
/// consecutive points where a row of that kind is violated by more than `tol`
/// (scaled units).
pub fn refinement_points(
    mission: &Mission,
    traj: &[Trajectory],
    fine: usize,
    tol: f64,
) -> Vec<Vec<(f64, u8)>> {
    use crate::problems::kinds;
    traj.iter()
        .map(|t| {
            // worst violation per kind at each fine point
            let worst: Vec<[f64; 4]> = (0..=fine)
                .map(|i| {
                    let mut w = [0.0f64; 4];
                    for r in path_rows(mission, &t.state(i as f64 / fine as f64, mission.g)) {
                        let k = r.kind.trailing_zeros() as usize;
                        w[k] = w[k].max(r.violation());
                    }
                    w
                })
                .collect();
            let mut out: Vec<(f64, u8)> = Vec::new();
            for k in 0..4 {
                let mut best: Option<(usize, f64)> = None;
                for (i, w) in worst.iter().enumerate() {
                    if w[k] > tol {
                        if best.is_none_or(|(_, b)| w[k] > b) {
                            best = Some((i, w[k]));
                        }
                    } else if let Some((bi, _)) = best.take() {
                        out.push((bi as f64 / fine as f64, 1 << k));
                    }
                }
                if let Some((bi, _)) = best {
                    out.push((bi as f64 / fine as f64, 1 << k));
                }
            }
            debug_assert!(out.iter().all(|p| p.1 & kinds::ALL != 0));
            out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            out
        })
        .collect()
}
