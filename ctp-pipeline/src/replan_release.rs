//! Re-planning after a release: an aircraft whose plan ends at or before
//! the re-plan time `at` has released its weapon ([`crate::replan`]).
//!
//! MODEL.md plans each aircraft up to its release (tau = 1, eq 6) and has
//! no post-release segment, so a released aircraft's trajectory is history:
//! it leaves the remainder (no start, no rows, no separation: every common
//! time of its pairs lies before its release). What it still decides is the
//! timing of the others. In a sequence (eq 8), consecutive aircraft keep
//! `T_next - T_prev = interval` (tight) or `>= interval` in true time, so the
//! first remaining aircraft after released ones is held against the last
//! release: `T'_next + at - R_prev = interval`, with `R_prev` the recorded
//! release time. That row is the [`AfterRelease`] term of the re-plan
//! (`{vehicle}.timing.after_release`), added to the solve's and the check's
//! terms like the flown-cost terms ([`crate::replan_cost`]); the
//! [`Anchor`] that defines it is carried into later re-plans of the same
//! remainder (the closed loop, [`crate::simulate`]), where the released
//! aircraft is no longer in the mission.
//!
//! A simultaneous arrival cannot be re-planned after a release (the others
//! would have to release at the same past instant), nor can a sequence in
//! which an aircraft released before one ahead of it in the order; both are
//! refused naming the aircraft and the times, and a `timing` event may give
//! the remaining aircraft a coordination of their own.
//!
//! `starts` sets the remaining aircraft's starts and finds the released
//! ones; [`resolve_timing`] re-derives the timing; [`anchor_terms`] is the
//! row.

use crate::replan::{kinematics, set_start, JunctionState};
use crate::CtpError;
use ctp_autodiff::{Out, Scalar};
use ctp_model::declare::{vehicle_term, Duration, Kind, Row, TermSet, VehicleAt, VehicleTerm};
use ctp_model::scaling::TIME;
use ctp_model::scenario::{Scenario, Timing};
use ctp_model::Trajectory;
use serde::{Deserialize, Serialize};

/// An aircraft that has released by the re-plan time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Released {
    /// Vehicle name.
    pub vehicle: String,
    /// Its release time, s, in the parent plan's time.
    pub release_s: f64,
}

/// The sequence continues after a released aircraft: the first remaining
/// aircraft of the order (or the only one left) arrives `interval_s` after
/// (tight) or at least `interval_s` after `release_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Anchor {
    /// The released aircraft.
    pub after: String,
    /// Its release, s, in the time of the mission the anchor belongs to
    /// (negative: before that mission's start).
    pub release_s: f64,
    /// The sequence interval, s.
    pub interval_s: f64,
    /// `= interval` (true) or `>= interval`.
    pub tight: bool,
}

impl Anchor {
    /// The same anchor in a mission starting `at` seconds later.
    pub fn shifted(&self, at: f64) -> Anchor {
        Anchor {
            release_s: self.release_s - at,
            ..self.clone()
        }
    }
    /// The earliest (tight: the only) arrival it allows, s, in its
    /// mission's time.
    pub fn arrival_s(&self) -> f64 {
        self.release_s + self.interval_s
    }
}

/// The aircraft an anchor holds in `sc`: the first of a sequence order, or
/// the only aircraft.
pub fn anchored_vehicle(sc: &Scenario) -> Option<&str> {
    match &sc.timing {
        Timing::Sequence { order, .. } => order.first().map(String::as_str),
        Timing::Simultaneous if sc.vehicles.len() == 1 => Some(sc.vehicles[0].name.as_str()),
        Timing::Simultaneous => None,
    }
}

/// Re-derive the timing of `sc` (the remainder, its released aircraft
/// already removed from `vehicles`, the events applied) at `at`:
/// `released` are the aircraft released by `at` (parent time),
/// `carried` the parent's own anchor (parent time; dropped when
/// `timing_event`: a `timing` event sets the coordination anew). Released
/// aircraft leave the sequence order; the anchor of the remainder (its
/// time) is returned.
pub fn resolve_timing(
    sc: &mut Scenario,
    released: &[Released],
    carried: Option<&Anchor>,
    timing_event: bool,
    at: f64,
) -> Result<Option<Anchor>, String> {
    let mut anchor = carried.filter(|_| !timing_event).map(|a| a.shifted(at));
    let release = |n: &str| released.iter().find(|r| r.vehicle == n);
    let mut single = false;
    match &mut sc.timing {
        Timing::Sequence {
            order,
            interval_s,
            tight,
        } => {
            let k = order
                .iter()
                .position(|n| release(n).is_none())
                .unwrap_or(order.len());
            if let Some(late) = order[k..].iter().find_map(|n| release(n)) {
                return Err(format!(
                    "{} released at t = {:.3} s, before {} ahead of it in the sequence order: the order cannot hold",
                    late.vehicle, late.release_s, order[k]
                ));
            }
            if k > 0 {
                let last = release(&order[k - 1]).expect("released");
                anchor = Some(Anchor {
                    after: last.vehicle.clone(),
                    release_s: last.release_s - at,
                    interval_s: *interval_s,
                    tight: *tight,
                });
            }
            order.drain(..k);
            single = order.len() < 2;
        }
        Timing::Simultaneous => {
            if let (Some(r), false) = (released.first(), timing_event) {
                return Err(format!(
                    "{} released at t = {:.3} s and the arrival is simultaneous: the others would have to release then, before --at {at} s (a `timing` event can set the remaining aircraft's coordination)",
                    r.vehicle, r.release_s
                ));
            }
        }
    }
    if single {
        sc.timing = Timing::Simultaneous;
    }
    if let Some(a) = &anchor {
        let v = anchored_vehicle(sc).unwrap_or("?").to_string();
        if a.tight && a.arrival_s() <= 0.0 {
            return Err(format!(
                "{v} must release {} s after {} (released at t = {:.3} s), at t = {:.3} s, which is not after --at {at} s",
                a.interval_s,
                a.after,
                a.release_s + at,
                a.arrival_s() + at
            ));
        }
    }
    Ok(anchor)
}

/// The row `T' - release_s = interval_s` (tight) or `>= interval_s` of the
/// anchored aircraft (see the module).
#[derive(Clone, Debug)]
pub struct AfterRelease {
    /// The anchor, in the remainder's time.
    pub anchor: Anchor,
    /// The anchored vehicle's index in the remainder.
    pub vehicle: usize,
}

impl VehicleTerm for AfterRelease {
    type Inputs = Duration;
    fn name(&self) -> &str {
        "timing.after_release"
    }
    fn kind(&self) -> Kind {
        Kind::Terminal
    }
    fn applies(&self, j: usize) -> bool {
        j == self.vehicle
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        let name = "timing.after_release";
        let row = if self.anchor.tight {
            Row::equal_to(name, self.anchor.interval_s)
        } else {
            Row::at_least(name, self.anchor.interval_s)
        };
        vec![row.scale(TIME).unit("s")]
    }
    fn eval<S: Scalar>(&self, _j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        out.set(0, s.duration - self.anchor.release_s);
    }
}

/// The term of `anchor` on the remainder `sc` (none without an anchor).
pub fn anchor_terms(sc: &Scenario, anchor: Option<&Anchor>) -> TermSet {
    let mut t = TermSet::default();
    let Some(a) = anchor else { return t };
    if let Some(j) = anchored_vehicle(sc).and_then(|v| sc.vehicle_index(v)) {
        t.vehicle.push(vehicle_term(AfterRelease {
            anchor: a.clone(),
            vehicle: j,
        }));
    }
    t
}

/// The starts of `sc`'s aircraft at `at` (their planned states, [`set_start`]):
/// the junction states and each remaining aircraft's plan and junction in
/// its virtual time. Aircraft whose plan ends by `at` have released: they
/// leave `sc` and are returned with their release times; when every one
/// has, there is nothing to re-plan.
#[allow(clippy::type_complexity)]
pub(crate) fn starts<'p>(
    sc: &mut Scenario,
    plan: &'p [Trajectory],
    at: f64,
) -> Result<
    (
        Vec<JunctionState>,
        Vec<(&'p Trajectory, f64)>,
        Vec<Released>,
    ),
    CtpError,
> {
    let g = sc.gravity;
    let limits = sc.limits.clone();
    let mut junction = Vec::new();
    let mut trajs = Vec::new();
    let mut released = Vec::new();
    for v in sc.vehicles.iter_mut() {
        let t = plan.iter().find(|t| t.name == v.name).ok_or_else(|| {
            CtpError::Usage(format!("the plan has no trajectory of vehicle {}", v.name))
        })?;
        if at >= t.duration {
            released.push(Released {
                vehicle: v.name.clone(),
                release_s: t.duration,
            });
            continue;
        }
        let tau0 = at / t.duration;
        set_start(v, t, tau0, &limits, g);
        let (p, vel, acc) = kinematics(t, tau0);
        junction.push(JunctionState {
            name: v.name.clone(),
            position: p,
            velocity: vel,
            acceleration: acc,
        });
        trajs.push((t, tau0));
    }
    if trajs.is_empty() {
        let last = released
            .iter()
            .map(|r| format!("{} releases at t = {:.3} s", r.vehicle, r.release_s))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(CtpError::Usage(format!(
            "{last}: every aircraft has released by --at {at} s, nothing is left to re-plan"
        )));
    }
    sc.vehicles
        .retain(|v| !released.iter().any(|r| r.vehicle == v.name));
    Ok((junction, trajs, released))
}
