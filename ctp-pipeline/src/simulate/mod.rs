//! Closed-loop simulation: plan, fly the plan through the aircraft's
//! dynamics under a disturbance, re-plan from the measured states, repeat.
//!
//! The paper plans offline and closes on "real-time cooperative trajectory
//! planning" under "uncertain factors in the true battlefield environment".
//! This module is that loop:
//!
//! 1. the mission is solved ([`crate::pipeline::solve`]);
//! 2. every aircraft flies eqs (14)-(15) of MODEL.md in true time, states
//!    (x, y, h, v, gamma, psi) with v, gamma, psi air-relative, driven by the
//!    controls the flatness map recovers from its plan (eqs 27-29) plus the
//!    control noise, its ground track moved by the wind and the gusts
//!    ([`disturbance`]); a fixed-step classical RK4 of [`STEP_S`] (the plan's
//!    controls evaluated at the stage times, the disturbance held over the
//!    step), each segment between two re-plans cut into equal steps;
//! 3. at every re-plan time (every `replan_every_s` before the first
//!    release, and at each event's time) the mission is re-planned through
//!    [`crate::replan`] from the measured states (`measured_state` events:
//!    position and the air-relative speed, flight-path angle and heading;
//!    the controls are the plan's at that time) after the events of that
//!    time; the planner knows no wind, so the re-plans alone correct the
//!    drift;
//! 4. a re-plan that fails (an error, not converged or its check failing)
//!    leaves the previous plan in force, marked, and its events wait for the
//!    next re-plan (the obstacles they add are flown against from their
//!    time on either way);
//! 5. each aircraft releases at its plan's arrival time; the flown states
//!    are checked on every step ([`flown`]), and the release states give
//!    the miss distances.
//!
//! Everything but the measured latencies is deterministic: the same
//! scenario, events, disturbance and seed give the same flight bit for bit.

pub mod disturbance;
pub mod flown;
mod margin;
mod run;
mod start;

pub use disturbance::Disturbance;
pub use flown::{FlownCheck, RowMargin};
pub use margin::PlanMargin;
pub use run::simulate;

use crate::replan::Event;
use crate::CtpError;
use ctp_model::solution::VehicleSolution;
use serde::{Deserialize, Serialize};

/// The integration step, s.
pub const STEP_S: f64 = 0.02;
/// Every this many steps a sample is written to the flown trajectories (and
/// at every re-plan and release); the check reads every step.
pub const RECORD_EVERY: usize = 5;

/// An event and its time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimedEvent {
    /// Time of the event, s from the start.
    pub at_s: f64,
    /// The event.
    pub event: Event,
}

/// Events from the JSON of `--events FILE`: an array of event objects (or
/// one), each with `"at"` (s) beside the keys of [`Event`].
pub fn parse_events(text: &str, file: &str) -> Result<Vec<TimedEvent>, CtpError> {
    let usage = |m: String| CtpError::Usage(format!("{file}: {m}"));
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| usage(format!("not JSON: {e}")))?;
    let items = match v {
        serde_json::Value::Array(a) => a,
        other => vec![other],
    };
    let mut out = Vec::new();
    for (i, item) in items.into_iter().enumerate() {
        let n = i + 1;
        let serde_json::Value::Object(mut obj) = item else {
            return Err(usage(format!("event {n}: expected an object")));
        };
        let at = obj
            .remove("at")
            .ok_or_else(|| usage(format!("event {n}: `at` (s) is missing")))?;
        let at_s = at
            .as_f64()
            .filter(|t| t.is_finite() && *t > 0.0)
            .ok_or_else(|| {
                usage(format!(
                    "event {n}: at = {at}: must be a number of seconds > 0"
                ))
            })?;
        let event: Event = serde_json::from_value(serde_json::Value::Object(obj)).map_err(|e| {
            usage(format!(
                "event {n}: {e} (kinds: threat, no_fly_zone, target_moved, aircraft_lost, timing)"
            ))
        })?;
        if matches!(event, Event::MeasuredState { .. }) {
            return Err(usage(format!(
                "event {n}: measured_state: the simulation measures the states itself"
            )));
        }
        out.push(TimedEvent { at_s, event });
    }
    Ok(out)
}

/// How to simulate.
#[derive(Clone, Debug)]
pub struct SimOptions {
    /// Re-plan every this many seconds (while the next release is more
    /// than half a period away).
    pub replan_every_s: Option<f64>,
    /// Events; each triggers a re-plan at its time.
    pub events: Vec<TimedEvent>,
    /// Wind, gusts, control noise.
    pub disturbance: Disturbance,
    /// Seed of the disturbance.
    pub seed: u64,
    /// Integration step, s.
    pub step_s: f64,
    /// Planning margins.
    pub margin: PlanMargin,
    /// The solve and every re-plan.
    pub solve: crate::pipeline::SolveOptions,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            replan_every_s: None,
            events: Vec::new(),
            disturbance: Disturbance::default(),
            seed: 0,
            step_s: STEP_S,
            margin: PlanMargin::default(),
            solve: crate::pipeline::SolveOptions::default(),
        }
    }
}

/// One solve of the loop: the first plan or a re-plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplanLog {
    /// 0 for the first plan, then 1, 2, ...
    pub index: usize,
    /// When, s.
    pub t_s: f64,
    /// `plan`, `every` (the periodic re-plan) or `event`.
    pub trigger: String,
    /// The mission events applied, as planned for (with the margin; the
    /// measured states not listed).
    pub events: Vec<Event>,
    /// Wall time of the derivation, the solve and its check, s (the only
    /// field that is not deterministic).
    pub latency_s: f64,
    /// The largest distance of a measured position from the plan in
    /// force (re-plans), m.
    pub drift_m: Option<f64>,
    /// NLP iterations over its stages.
    pub iterations: usize,
    /// The pipeline's status (or `error`).
    pub status: String,
    /// Converged and the fine-grid check holds: the plan is flown.
    pub verified: bool,
    /// J of the new plan (checked).
    pub objective: Option<f64>,
    /// Largest relative junction mismatch (re-plans).
    pub junction: Option<f64>,
    /// The previous plan's remainder met the re-derived mission.
    pub previous_holds: Option<bool>,
    /// The verdict, or why the re-plan failed.
    pub message: String,
    /// A failed re-plan: the previous plan stays in force.
    pub kept_previous: bool,
}

/// A plan in force from `t0_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    /// The solve that made it ([`ReplanLog::index`]).
    pub index: usize,
    /// Its start, s.
    pub t0_s: f64,
    /// Its trajectories, in its own time (0 at `t0_s`).
    pub vehicles: Vec<VehicleSolution>,
}

/// An aircraft's flight.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Flight {
    /// Vehicle.
    pub name: String,
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Positions `[x, y, h]`, m.
    pub position: Vec<[f64; 3]>,
    /// Airspeed, m/s.
    pub v: Vec<f64>,
    /// Air-relative flight-path angle, degrees.
    pub gamma_deg: Vec<f64>,
    /// Air-relative heading, degrees.
    pub psi_deg: Vec<f64>,
    /// Wind (constant + gust) at the sample, m/s.
    pub wind: Vec<[f64; 3]>,
    /// Release time, s (`None`: lost before).
    pub release_s: Option<f64>,
    /// Time it was lost (an `aircraft_lost` event), s.
    pub lost_s: Option<f64>,
    /// The release's miss distance on its target, m.
    pub miss_m: Option<f64>,
}

/// What a simulation gives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimReport {
    /// Scenario name.
    pub scenario: String,
    /// The disturbance (compact form).
    pub disturbance: String,
    /// Its seed.
    pub seed: u64,
    /// Integration step, s.
    pub step_s: f64,
    /// The planning margins.
    pub margin: PlanMargin,
    /// Every solve, the first plan first.
    pub solves: Vec<ReplanLog>,
    /// Every plan flown, in order.
    pub plans: Vec<PlanRecord>,
    /// The flights, in the scenario's vehicle order.
    pub flights: Vec<Flight>,
    /// The flown states against the mission's rows.
    pub check: FlownCheck,
    /// Arrival-time error, s: simultaneous, the spread of the release
    /// times; a sequence, the largest deviation of consecutive releases
    /// from the interval (tight), or shortfall below it (not tight).
    pub arrival_spread_s: Option<f64>,
}

impl SimReport {
    /// Re-plans (the first plan not counted).
    pub fn replans(&self) -> impl Iterator<Item = &ReplanLog> {
        self.solves.iter().skip(1)
    }
    /// Every solve verified, and the flown states meet the mission.
    pub fn success(&self) -> bool {
        self.solves.iter().all(|s| s.verified) && self.check.holds
    }
    /// The largest miss distance, m.
    pub fn max_miss_m(&self) -> Option<f64> {
        self.flights
            .iter()
            .filter_map(|f| f.miss_m)
            .fold(None, |a, m| Some(a.map_or(m, |a: f64| a.max(m))))
    }
    /// The report with its latencies zeroed (for comparing runs).
    pub fn without_times(&self) -> SimReport {
        let mut r = self.clone();
        for s in &mut r.solves {
            s.latency_s = 0.0;
        }
        r
    }
}
