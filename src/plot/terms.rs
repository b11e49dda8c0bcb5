//! Every term of a solve, evaluated on the plotted samples: where its
//! bounds go on the figures.
//!
//! A row that reads exactly one plotted quantity (a user's `h <= 6000`
//! ceiling, the built-in terminal altitude, speed and flight-path angle)
//! is found by comparing its values with the quantities on every sample,
//! and its bounds are drawn on that quantity's panel (path rows as lines,
//! terminal rows as a bar at the arrival time). The other rows get their
//! own panel (path and pairwise rows: value over time with bounds) or a
//! line in the table of terminal conditions. The threat and no-fly
//! clearance rows (eqs 4-5) are summed up as each aircraft's smallest
//! clearance over time. Radar exposure follows MODEL.md:
//! `P_d,r = 1 / (1 + (c2_r R_r^4 / rcs_r)^c1_r)`, `PRD = 1 - prod_r (1 -
//! P_d,r)`.

use super::{Series, DEG};
use ctp_model::declare::{DynVehicleTerm, Kind, Row, TermSet, VehicleAt};
use ctp_model::terms::prd;
use ctp_model::{Mission, Trajectory};

/// A quantity with its own panel in the time plots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// Altitude h, m.
    H,
    /// Speed v, m/s.
    V,
    /// Flight-path angle gamma (rad; drawn in degrees).
    Gamma,
    /// Bank angle mu (rad; drawn in degrees).
    Mu,
    /// Longitudinal load n_x, g.
    NX,
    /// Normal load n_h, g.
    NH,
}

impl Quantity {
    const ALL: [Quantity; 6] = [
        Quantity::H,
        Quantity::V,
        Quantity::Gamma,
        Quantity::Mu,
        Quantity::NX,
        Quantity::NH,
    ];
    /// The value (SI) at a state.
    pub fn of(self, s: &VehicleAt<f64>) -> f64 {
        match self {
            Quantity::H => s.pos[2],
            Quantity::V => s.v,
            Quantity::Gamma => s.gamma,
            Quantity::Mu => s.mu(),
            Quantity::NX => s.n_x,
            Quantity::NH => s.n_h(),
        }
    }
    /// A value in the unit of its panel (angles in degrees).
    pub fn axis(self, si: f64) -> f64 {
        match self {
            Quantity::Gamma | Quantity::Mu => si * DEG,
            _ => si,
        }
    }
}

/// Bounds of a path row that reads one quantity.
#[derive(Clone, Debug)]
pub struct QuantityBound {
    /// The quantity.
    pub quantity: Quantity,
    /// `term` or `term.row`, with the vehicles it applies to when not all.
    pub label: String,
    /// Lower and upper bound in the panel's unit (infinite: none).
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// A terminal row that reads one quantity, for one vehicle.
#[derive(Clone, Debug)]
pub struct Arrival {
    /// Row label (`terminal.h`, a user term's name).
    pub label: String,
    /// The quantity.
    pub quantity: Quantity,
    /// Vehicle index.
    pub vehicle: usize,
    /// Arrival time T_j, s.
    pub t: f64,
    /// Value at arrival, in the panel's unit.
    pub value: f64,
    /// Bounds, in the panel's unit.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// One curve of a row: vehicle or pair name, colour index, points (t, value).
pub type RowCurve = (String, usize, Vec<(f64, f64)>);

/// A row over time with its bounds, one curve per vehicle or pair.
#[derive(Clone, Debug)]
pub struct RowPanel {
    /// Row name, e.g. `climb` or `sep_vertical[UCAV1,UCAV2]`.
    pub label: String,
    /// Unit of values and bounds (`deg` for a row in rad).
    pub unit: String,
    /// Bounds in `unit`.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Curves: (curve name, colour index, points (t, value)).
    pub curves: Vec<RowCurve>,
}

/// One terminal condition of one vehicle, for the table.
#[derive(Clone, Debug)]
pub struct TerminalLine {
    /// Vehicle index.
    pub vehicle: usize,
    /// Row name.
    pub row: String,
    /// Value at arrival, in `unit`.
    pub value: f64,
    /// Bounds.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Unit.
    pub unit: String,
    /// The row's scale in `unit` per scaled unit (for the check's tolerance).
    pub scale: f64,
}

/// Radar exposure of one vehicle over time.
#[derive(Clone, Debug)]
pub struct Exposure {
    /// Per radar (in the mission's order), P_d,r at each sample.
    pub per_radar: Vec<Vec<f64>>,
    /// PRD at each sample.
    pub total: Vec<f64>,
    /// J_prd (trapezoid mean of PRD over the samples, in virtual time).
    pub mean: f64,
}

/// Everything the figures draw of the terms.
#[derive(Clone, Debug, Default)]
pub struct TermTraces {
    /// User path rows on quantity panels.
    pub bounds: Vec<QuantityBound>,
    /// Terminal rows on quantity panels.
    pub arrivals: Vec<Arrival>,
    /// User path rows with their own panel.
    pub path: Vec<RowPanel>,
    /// Pairwise rows other than the built-in separation (its own figure).
    pub pair: Vec<RowPanel>,
    /// Terminal rows not on a quantity panel.
    pub terminal: Vec<TerminalLine>,
    /// Per vehicle, the smallest threat / no-fly clearance (m) per sample
    /// and the obstacle term of the smallest value over the flight.
    pub clearance: Vec<(Vec<f64>, String)>,
    /// Radar exposure per vehicle (empty without radars).
    pub exposure: Vec<Exposure>,
}

/// Largest relative difference for a row to count as a quantity.
const SAME_RTOL: f64 = 1e-9;

/// States whose every field differs from every other (a deterministic
/// pseudo-random draw within flight-like ranges): a row equals a quantity
/// on all of them only if it reads that quantity. (On a trajectory, a
/// level flight makes `vh` and `gamma` both zero.)
fn probe_states() -> Vec<VehicleAt<f64>> {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut u = move |lo: f64, hi: f64| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        lo + (hi - lo) * ((x >> 11) as f64 / (1u64 << 53) as f64)
    };
    (0..8)
        .map(|k| {
            let tau = (k as f64 + 0.5) / 8.0;
            let mut s = VehicleAt::nan(tau);
            s.duration = u(50.0, 300.0);
            s.t = tau * s.duration;
            s.pos = [u(-5e4, 5e4), u(-5e4, 5e4), u(500.0, 9000.0)];
            s.vel = [u(-300.0, 300.0), u(-300.0, 300.0), u(-80.0, 80.0)];
            s.acc = [u(-30.0, 30.0), u(-30.0, 30.0), u(-30.0, 30.0)];
            s.v = u(120.0, 320.0);
            s.gamma = u(-0.6, 0.6);
            s.psi = u(-3.0, 3.0);
            s.n_x = u(-0.7, 0.9);
            s.a = u(0.3, 4.0);
            s.b = u(-3.0, 3.0);
            s
        })
        .collect()
}

/// The quantity row `vals` (of the probe states) equals, if any.
fn quantity_of(vals: &[f64], states: &[VehicleAt<f64>]) -> Option<Quantity> {
    Quantity::ALL.into_iter().find(|&q| {
        vals.len() == states.len()
            && vals.iter().zip(states).all(|(&v, s)| {
                let x = q.of(s);
                v.is_finite() && (v - x).abs() <= SAME_RTOL * x.abs().max(1.0)
            })
    })
}

/// A row's bounds and values in a readable unit (rad as deg).
fn readable(row: &Row) -> (String, f64) {
    if row.unit == "rad" {
        ("deg".into(), DEG)
    } else {
        (row.unit.to_string(), 1.0)
    }
}

/// The label of a row of term `term`.
fn row_label(term: &str, row: &Row) -> String {
    if row.name == term || row.name.starts_with(&format!("{term}.")) {
        row.name.clone()
    } else {
        format!("{term}.{}", row.name)
    }
}

/// Evaluate the terms on the samples of `series` (the mission's built-in
/// terms when `terms` is `None`).
pub(super) fn trace(
    mission: &Mission,
    terms: Option<&TermSet>,
    traj: &[Trajectory],
    series: &[Series],
) -> TermTraces {
    let builtin = ctp_model::builtin::mission_terms(mission);
    let terms = terms.unwrap_or(&builtin);
    let builtin_names = builtin.names();
    let mut out = TermTraces {
        clearance: clearance_slots(mission, series),
        ..TermTraces::default()
    };
    let index = |s: &Series| mission.vehicles.iter().position(|v| v.name == s.name);
    let mut vals = Vec::new();
    let probes = probe_states();
    for term in &terms.vehicle {
        let user = !builtin_names.iter().any(|n| n == term.name());
        let obstacle = term.name().starts_with("threat.") || term.name().starts_with("nofly.");
        let kind = term.kind();
        if kind.is_cost() || kind == Kind::Initial || (kind == Kind::Path && !user && !obstacle) {
            continue;
        }
        let mut panels: Vec<RowPanel> = Vec::new();
        for s in series {
            let Some(j) = index(s) else { continue };
            if !term.applies(j) {
                continue;
            }
            let rows = term.rows(j);
            // the quantity each row reads, from the probe states
            let probe = row_values(&**term, j, rows.len(), &probes, &mut vals);
            // values of every row at every sample
            let table = row_values(&**term, j, rows.len(), &s.at, &mut vals);
            if obstacle {
                if let Some(slot) = out.clearance.get_mut(j) {
                    fold_clearance(slot, &table[0], term.name());
                }
                continue;
            }
            for ((row, v), pv) in rows.iter().zip(&table).zip(&probe) {
                let q = quantity_of(pv, &probes);
                let label = row_label(term.name(), row);
                record_row(&mut out, &mut panels, kind, (label, row, q), (s, j), v);
            }
        }
        out.path.extend(panels);
    }
    for (c, _) in &mut out.clearance {
        if c.iter().all(|v| *v == f64::INFINITY) {
            c.clear();
        }
    }
    out.pair = pair_panels(mission, terms, traj, series);
    out.exposure = exposure(mission, series);
    out
}

/// Where row `row` (`label`, the quantity `q` it reads) of vehicle `j`'s
/// term of kind `kind` goes, with its values `v` at the samples of `s`: a
/// path row's bound on its quantity's figure or its own panel, a terminal
/// row's arrival mark or line.
fn record_row(
    out: &mut TermTraces,
    panels: &mut Vec<RowPanel>,
    kind: Kind,
    (label, row, q): (String, &Row, Option<Quantity>),
    (s, j): (&Series, usize),
    v: &[f64],
) {
    match (kind, q) {
        (Kind::Path, Some(q)) => {
            if !out
                .bounds
                .iter()
                .any(|b| b.label == label && b.quantity == q)
            {
                out.bounds.push(QuantityBound {
                    quantity: q,
                    label,
                    lo: q.axis(row.lo),
                    hi: q.axis(row.hi),
                });
            }
        }
        (Kind::Path, None) => {
            let (unit, f) = readable(row);
            let pts = s.t.iter().zip(v).map(|(&t, &x)| (t, x * f)).collect();
            match panels.iter_mut().find(|p| p.label == label) {
                Some(p) => p.curves.push((s.name.clone(), j, pts)),
                None => panels.push(RowPanel {
                    label,
                    unit,
                    lo: row.lo * f,
                    hi: row.hi * f,
                    curves: vec![(s.name.clone(), j, pts)],
                }),
            }
        }
        (_, Some(q)) => out.arrivals.push(Arrival {
            label,
            quantity: q,
            vehicle: j,
            t: s.duration,
            value: q.axis(*v.last().unwrap_or(&f64::NAN)),
            lo: q.axis(row.lo),
            hi: q.axis(row.hi),
        }),
        (_, None) => {
            let (unit, f) = readable(row);
            out.terminal.push(TerminalLine {
                vehicle: j,
                row: label,
                value: v.last().copied().unwrap_or(f64::NAN) * f,
                lo: row.lo * f,
                hi: row.hi * f,
                unit,
                scale: row.scale * f,
            });
        }
    }
}

/// The values of each of the `rows` rows of vehicle `j`'s `term` at
/// every state of `at`, row by row.
fn row_values(
    term: &dyn DynVehicleTerm,
    j: usize,
    rows: usize,
    at: &[VehicleAt<f64>],
    vals: &mut Vec<f64>,
) -> Vec<Vec<f64>> {
    let mut table = vec![Vec::with_capacity(at.len()); rows];
    for st in at {
        term.values(j, st, vals);
        for (r, v) in table.iter_mut().zip(vals.iter()) {
            r.push(*v);
        }
    }
    table
}

/// Fold an obstacle term's clearance `row` into a vehicle's clearance
/// slot (the pointwise minimum), naming the term when it lowers the
/// slot's minimum.
fn fold_clearance(slot: &mut (Vec<f64>, String), row: &[f64], name: &str) {
    let before = slot.0.iter().copied().fold(f64::INFINITY, f64::min);
    for (a, &b) in slot.0.iter_mut().zip(row) {
        *a = a.min(b);
    }
    let after = slot.0.iter().copied().fold(f64::INFINITY, f64::min);
    if after < before {
        slot.1 = name.to_string();
    }
}

/// One empty clearance slot per mission vehicle (infinite: no obstacle).
fn clearance_slots(mission: &Mission, series: &[Series]) -> Vec<(Vec<f64>, String)> {
    mission
        .vehicles
        .iter()
        .map(|v| {
            let n = series
                .iter()
                .find(|s| s.name == v.name)
                .map_or(0, |s| s.at.len());
            (vec![f64::INFINITY; n], String::new())
        })
        .collect()
}

/// The pairwise rows other than the built-in separation, over the common
/// time of each pair.
fn pair_panels(
    mission: &Mission,
    terms: &TermSet,
    traj: &[Trajectory],
    series: &[Series],
) -> Vec<RowPanel> {
    let g = mission.g;
    let mut panels: Vec<RowPanel> = Vec::new();
    let mut vals = Vec::new();
    let n = super::SAMPLES;
    let mut pair_index = 0;
    for term in terms.pair.iter().filter(|t| t.name() != "separation") {
        for (a, sa) in series.iter().enumerate() {
            for (b, sb) in series.iter().enumerate().skip(a + 1) {
                let (Some(j), Some(k)) = (
                    mission.vehicles.iter().position(|v| v.name == sa.name),
                    mission.vehicles.iter().position(|v| v.name == sb.name),
                ) else {
                    continue;
                };
                if !term.applies(j, k) {
                    continue;
                }
                let rows = term.rows(j, k);
                let t_end = sa.duration.min(sb.duration);
                let mut table = vec![Vec::with_capacity(n); rows.len()];
                for i in 0..n {
                    let t = t_end * i as f64 / (n - 1) as f64;
                    let at = |tr: &Trajectory| {
                        let mut st = tr.at((t / tr.duration).clamp(0.0, 1.0), g);
                        st.t = t;
                        st
                    };
                    term.values(j, k, &at(&traj[a]), &at(&traj[b]), &mut vals);
                    for (r, v) in table.iter_mut().zip(&vals) {
                        r.push((t, *v));
                    }
                }
                for (row, pts) in rows.iter().zip(table) {
                    let (unit, f) = readable(row);
                    let label = row_label(term.name(), row);
                    let pts: Vec<(f64, f64)> = pts.into_iter().map(|(t, v)| (t, v * f)).collect();
                    let name = format!("{} – {}", sa.name, sb.name);
                    match panels.iter_mut().find(|p| p.label == label) {
                        Some(p) => p.curves.push((name, pair_index, pts)),
                        None => panels.push(RowPanel {
                            label,
                            unit,
                            lo: row.lo * f,
                            hi: row.hi * f,
                            curves: vec![(name, pair_index, pts)],
                        }),
                    }
                }
                pair_index += 1;
            }
        }
    }
    panels
}

/// P_d per radar and PRD per vehicle on its samples.
pub(super) fn exposure(mission: &Mission, series: &[Series]) -> Vec<Exposure> {
    let radars = mission.radar_models();
    if radars.is_empty() {
        return Vec::new();
    }
    series
        .iter()
        .map(|s| {
            let per_radar: Vec<Vec<f64>> = radars
                .iter()
                .map(|r| {
                    s.pos
                        .iter()
                        .map(|p| prd(p, std::slice::from_ref(r)))
                        .collect()
                })
                .collect();
            let total: Vec<f64> = s.pos.iter().map(|p| prd(p, &radars)).collect();
            let n = total.len();
            let mean = if n >= 2 {
                let inner: f64 = total[1..n - 1].iter().sum();
                (inner + 0.5 * (total[0] + total[n - 1])) / (n - 1) as f64
            } else {
                f64::NAN
            };
            Exposure {
                per_radar,
                total,
                mean,
            }
        })
        .collect()
}
