//! Re-planning in flight: the remaining trajectories of every aircraft from
//! where the aircraft are at `t = at`, after events (a pop-up threat or
//! no-fly zone, a target moved, an aircraft lost, new timing, a measured
//! state off the plan).
//!
//! The paper closes on "real-time cooperative trajectory planning" under
//! "uncertain factors in the true battlefield environment". A re-plan here
//! is the same Problem 4 (MODEL.md) on a derived scenario, so that every
//! term, the refinement, the check and the continuous separation apply
//! unchanged:
//!
//! * each aircraft starts at its planned (or measured) state at `t = at`:
//!   position, speed, flight-path angle, heading and the controls
//!   (mu, n_x, n_h) become its initial conditions Phi_0 (eq 24), so the new
//!   plan joins the old one with continuous position, velocity,
//!   acceleration and controls (the initial rows hold within the solve's
//!   feasibility tolerance);
//! * all aircraft start the remainder at the same instant, so simultaneous
//!   arrival and sequence intervals (eq 8) keep their meaning for the
//!   remaining durations `T_j - at`; an aircraft that has released by `at`
//!   leaves the remainder, and the next one of a sequence is held against
//!   its release ([`crate::replan_release`]);
//! * the objective is the mission's over the whole flight, the part flown
//!   fixed ([`crate::replan_cost`]): a re-plan without events has the
//!   parent's remainder as its optimum;
//! * the solve is warm-started from the old plan's remainder in the new
//!   virtual time tau' = (tau - tau_at) / (1 - tau_at), exactly: on the
//!   remainder's own knots (Boehm insertion of tau_at to multiplicity 3,
//!   then insertions back to the scenario's control points,
//!   [`exact_start`]; each vehicle of Problem 4 has its knot vector), moved
//!   out of the pop-up obstacles ([`crate::replan_start`]), with the
//!   parent's multipliers carried onto the new rows by name
//!   ([`carry_remainder`]).
//!
//! The written plan records what it re-plans ([`ReplanRecord`]: the parent
//! file's SHA-256, `at`, the events); [`check_replan`] re-derives the
//! scenario from that record and the parent file and checks the junction.

use crate::pipeline::{problem4, solve_with, Init, Multipliers, SolveOptions, SolveReport};
use crate::replan_release::{anchor_terms, resolve_timing, starts};
pub use crate::replan_release::{Anchor, Released};
use crate::CtpError;
use ctp_model::bspline::{Knots, Spline};
use ctp_model::declare::place_tag;
use ctp_model::scenario::{
    rad2deg, InitialControls, Limits, NoFlyZone, Scenario, Threat, Timing, Vehicle,
};
use ctp_model::verify::{check_terms, CheckOptions, CheckReport};
use ctp_model::Trajectory;
use serde::{Deserialize, Serialize};

/// Something that happened by the time of the re-plan. In JSON, an object
/// with `"kind"` and the variant's keys (snake case), e.g.
/// `{"kind": "threat", "name": "POP1", "center": [8000, 9000, 0], "radius": 2500}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Event {
    /// A pop-up threat (hemisphere, eq 4).
    Threat {
        /// Unique among the scenario's threats.
        name: String,
        /// `[x, y, h]`, m.
        center: [f64; 3],
        /// m.
        radius: f64,
    },
    /// A pop-up no-fly zone (vertical cylinder, eq 5).
    NoFlyZone {
        /// Unique among the scenario's no-fly zones.
        name: String,
        /// `[x, y]`, m.
        center: [f64; 2],
        /// m.
        radius: f64,
    },
    /// A target moved to `position`.
    TargetMoved {
        /// A target of the scenario.
        target: String,
        /// `[x, y, h]`, m.
        position: [f64; 3],
    },
    /// An aircraft is lost: it leaves the plan (and the sequence order).
    AircraftLost {
        /// A vehicle of the scenario.
        vehicle: String,
    },
    /// New arrival-time coordination for the remaining aircraft.
    Timing {
        /// As the scenario's `timing`.
        timing: Timing,
    },
    /// An aircraft's measured state, off its plan: the re-plan starts it
    /// there instead of at its planned state (a value beyond a limit put
    /// on it, [`crate::replan_start::onto_limits`]).
    MeasuredState {
        /// A vehicle of the scenario.
        vehicle: String,
        /// `[x, y, h]`, m.
        position: [f64; 3],
        /// m/s.
        speed: f64,
        /// Degrees.
        gamma_deg: f64,
        /// Degrees, from +x towards +y.
        heading_deg: f64,
        /// The controls; the planned ones at `at` when absent.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        controls: Option<InitialControls>,
    },
}

/// What a re-planned solution file records under its `replan` key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplanRecord {
    /// SHA-256 of the parent plan file's bytes.
    pub parent_sha256: String,
    /// The parent's scenario content hash (`Scenario::content_hash`).
    pub parent_scenario_sha256: String,
    /// Time into the parent plan, s.
    pub at_s: f64,
    /// The events, in the order applied.
    pub events: Vec<Event>,
    /// The aircraft released by `at` (parent time), which leave the
    /// remainder ([`crate::replan_release`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub released: Vec<Released>,
    /// The parent's own anchor to an earlier release (parent time), when
    /// the parent is the remainder after one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor: Option<Anchor>,
    /// The measured values put on a limit they lay beyond, one line each
    /// ([`Replan::notes`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// An aircraft's state at the junction, in true time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JunctionState {
    /// Vehicle name.
    pub name: String,
    /// Position, m.
    pub position: [f64; 3],
    /// Velocity, m/s.
    pub velocity: [f64; 3],
    /// Acceleration, m/s^2.
    pub acceleration: [f64; 3],
}

/// A derived re-plan problem.
#[derive(Clone, Debug)]
pub struct Replan {
    /// The remainder's scenario.
    pub scenario: Scenario,
    /// The warm start: the parent's remainder, re-fitted.
    pub init: Init,
    /// Where each remaining aircraft is at `at` (planned or measured).
    pub junction: Vec<JunctionState>,
    /// The parent's remainders, exactly ([`exact_remainder`]).
    pub remainder: Vec<Trajectory>,
    /// The record written into the new plan.
    pub record: ReplanRecord,
    /// The terms that make the remainder's objective the mission's over
    /// the whole flight ([`crate::replan_cost`]): added to the solve's and
    /// the check's terms.
    pub terms: ctp_model::declare::TermSet,
    /// The remainder's first aircraft held against the last release (its
    /// time), when aircraft have released ([`crate::replan_release`]).
    pub anchor: Option<Anchor>,
    /// The measured values put on a limit they lay beyond, one note each
    /// ([`crate::replan_start::onto_limits`]).
    pub notes: Vec<String>,
}

/// `sha256:<hex>` of a file's bytes (the parent's hash in [`ReplanRecord`]).
pub fn file_sha256(bytes: &[u8]) -> String {
    ctp_model::scenario::fingerprint(bytes)
}

fn usage(msg: String) -> CtpError {
    CtpError::Usage(msg)
}

/// Position, velocity and acceleration in true time at virtual time `tau`.
pub fn kinematics(t: &Trajectory, tau: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let pt = t.spline.eval(tau);
    let d = t.duration;
    (pt.p, pt.d1.map(|v| v / d), pt.d2.map(|v| v / (d * d)))
}

/// The parent's remainder from `tau0` on, as a spline in the new virtual
/// time on `m` uniform control points: the first and last three control
/// points reproduce the remainder's position and first and second
/// derivatives at both ends exactly (so the start meets the junction and
/// the end the parent's terminal state), the others are a least-squares fit
/// to 8 m samples of its positions.
pub fn remainder(t: &Trajectory, tau0: f64, at: f64, m: usize) -> Trajectory {
    Trajectory {
        name: t.name.clone(),
        duration: t.duration - at,
        spline: fit_remainder(t, tau0, Knots::new(m)),
    }
}

/// The spline of [`remainder`] on the knots `knots`.
fn fit_remainder(t: &Trajectory, tau0: f64, knots: Knots) -> Spline {
    let n = 8 * knots.num_control_points();
    let s: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
    let pts: Vec<[f64; 3]> = s
        .iter()
        .map(|&u| t.spline.eval(tau0 + u * (1.0 - tau0)).p)
        .collect();
    let c = 1.0 - tau0;
    let ends = [t.spline.eval(tau0), t.spline.eval(1.0)]
        .map(|e| [e.p, e.d1.map(|v| v * c), e.d2.map(|v| v * c * c)]);
    fit_with_ends(&s, &pts, knots, ends)
}

/// The parent's remainder from `tau0` on, exactly: the knot `tau0`
/// inserted to multiplicity 3 (Boehm), the right-hand piece kept and its
/// knots mapped onto `[0, 1]` (a clamped cubic on non-uniform knots, which
/// the check takes as it is).
pub fn exact_remainder(t: &Trajectory, tau0: f64, at: f64) -> Result<Trajectory, String> {
    let mut sp = t.spline.clone();
    if tau0 > 0.0 {
        while sp.knots.as_slice().iter().filter(|&&u| u == tau0).count() < 3 {
            sp = sp.insert_knot(tau0)?;
        }
        let u = sp.knots.as_slice();
        let k = u.iter().position(|&x| x == tau0).expect("inserted");
        let mut knots = vec![0.0];
        knots.extend(
            u[k..]
                .iter()
                .map(|&x| ((x - tau0) / (1.0 - tau0)).clamp(0.0, 1.0)),
        );
        sp = Spline::with_knots(knots, sp.control_points[k - 1..].to_vec())?;
    }
    Ok(Trajectory {
        name: t.name.clone(),
        duration: t.duration - at,
        spline: sp,
    })
}

/// The warm start on the exact remainder's knots: the parent's remainder
/// ([`exact_remainder`]) brought to `m` control points by exact knot
/// insertions in its longest spans ([`Spline::with_control_points`]), so
/// that the re-plan starts on the parent's curve and timing exactly and
/// meets every row the parent met. When its first span, from the junction
/// to the parent's next knot, is shorter than [`MIN_FIRST_SPAN`] of a
/// uniform span (the junction's rows at `tau = 0` would weigh the first
/// control points by the inverse square of that span), that knot is left
/// out, the others brought to `m` the same way, and the remainder fitted
/// onto them with both ends exact (as [`remainder`]): the same curve
/// but near the junction. `None` (the caller re-fits onto the uniform
/// knots) when the remainder has more than `m` control points (a parent
/// on more control points than the re-plan's) or a single span.
///
/// `t` is the parent's trajectory, `tau0` the junction in its virtual
/// time, `rest` its exact remainder.
pub fn exact_start(t: &Trajectory, tau0: f64, rest: &Trajectory, m: usize) -> Option<Trajectory> {
    use ctp_model::bspline::DEGREE;
    let u = rest.spline.knots.as_slice();
    if u[DEGREE + 1] * ((m - DEGREE) as f64) >= MIN_FIRST_SPAN {
        let spline = rest.spline.with_control_points(m).ok()?;
        return Some(Trajectory {
            spline,
            ..rest.clone()
        });
    }
    let mut k = u.to_vec();
    k.remove(DEGREE + 1);
    let n = k.len() - DEGREE - 1;
    let knots = Spline::with_knots(k, vec![[0.0; 3]; n])
        .and_then(|s| s.with_control_points(m))
        .ok()?
        .knots;
    Some(Trajectory {
        spline: fit_remainder(t, tau0, knots),
        ..rest.clone()
    })
}

/// The shortest first span of a warm start on the exact remainder's knots
/// ([`exact_start`]), as a fraction of a uniform span `1 / (m - 3)`.
pub const MIN_FIRST_SPAN: f64 = 0.125;

/// Least-squares fit of the control points on `knots` to `points` at `taus`,
/// with the first and last three control points fixed by the position and
/// first two derivatives at `tau = 0` (`ends[0]`) and `tau = 1`
/// (`ends[1]`); fewer than 7 control points leave no free one, and the
/// plain fit is used.
fn fit_with_ends(
    taus: &[f64],
    points: &[[f64; 3]],
    knots: Knots,
    ends: [[[f64; 3]; 3]; 2],
) -> Spline {
    let m = knots.num_control_points();
    if m < 7 {
        return Spline::fit_on(knots, taus, points);
    }
    let mut cps = vec![[0.0; 3]; m];
    // tau = 0: n[d][i] for control points 0..3 (lower triangular in d, i)
    let b0 = knots.basis_at(0.0);
    let b1 = knots.basis_at(1.0);
    for c in 0..3 {
        for d in 0..3 {
            let known: f64 = (0..d).map(|i| b0.n[d][i] * cps[b0.first + i][c]).sum();
            cps[b0.first + d][c] = (ends[0][d][c] - known) / b0.n[d][d];
            // tau = 1: control points m-1, m-2, m-3 (basis indices 3, 2, 1)
            let known: f64 = (0..d)
                .map(|i| b1.n[d][3 - i] * cps[b1.first + 3 - i][c])
                .sum();
            cps[b1.first + 3 - d][c] = (ends[1][d][c] - known) / b1.n[d][3 - d];
        }
    }
    let free = 3..m - 3;
    let nf = free.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(taus.len(), nf);
    let mut rhs = nalgebra::DMatrix::<f64>::zeros(taus.len(), 3);
    for (r, &u) in taus.iter().enumerate() {
        let b = knots.basis_at(u);
        for c in 0..3 {
            rhs[(r, c)] = points[r][c];
        }
        for i in 0..4 {
            let k = b.first + i;
            if free.contains(&k) {
                a[(r, k - 3)] = b.n[0][i];
            } else {
                for c in 0..3 {
                    rhs[(r, c)] -= b.n[0][i] * cps[k][c];
                }
            }
        }
    }
    let ata = a.transpose() * &a;
    let atb = a.transpose() * rhs;
    match nalgebra::Cholesky::new(ata) {
        Some(ch) => {
            let sol = ch.solve(&atb);
            for i in 0..nf {
                for c in 0..3 {
                    cps[3 + i][c] = sol[(i, c)];
                }
            }
            Spline {
                knots,
                control_points: cps,
            }
        }
        None => Spline::fit_on(knots, taus, points),
    }
}

/// The parent's multipliers `m` carried onto the remainder's NLP rows by
/// name. `tau0(v)` is vehicle `v`'s junction in its old virtual time
/// (`None`: not in the remainder); `n_new` the remainder's collocation
/// intervals. A point at old virtual time `x` is at `x' = (x - tau0) / (1 -
/// tau0)` on the remainder.
///
/// * Grid rows `base[k]` of a vehicle: new point `k'` lies at old virtual
///   time `tau0 + k' (1 - tau0) / n_new`; a grid's multipliers sample a
///   measure along tau, so each new point carries the old density
///   (interpolated) times its own width. (Carried instead as point rows at
///   `x'`, on the exact remainder's knots, they leave the SQP's re-plans
///   as they are and slow Ipopt's: docs/replanning.md.)
/// * Refinement rows `base[tau=x]` after the junction: the same row at
///   `x'` with the same multiplier (a point row is a point mass); the
///   pipeline adds those points before the first solve
///   ([`crate::pipeline::named_points`]), so a remainder that keeps the
///   parent's shape has the parent's active rows from the start.
/// * Pairwise rows `term[a,b]...[k]` / `[tau=x]`, placed at common time
///   `t = frac T_early`: the same maps with the earlier arrival's `tau0`
///   (`t - at = frac' (T_early - at)`).
/// * One-place rows (terminal, timing) keep their multiplier; the initial
///   rows (`{v}.initial.*`) are new conditions and start at 0.
pub fn carry_remainder(
    m: &Multipliers,
    tau0: &dyn Fn(&str) -> Option<f64>,
    n_new: usize,
) -> Multipliers {
    let n_old = m.collocation_intervals;
    let mut out = Vec::new();
    let mut grids: Vec<(&str, f64)> = Vec::new();
    for (row, l) in &m.rows {
        let Some(t0) = row_tau0(row, tau0) else {
            continue;
        };
        match row.strip_suffix(']').and_then(|h| h.rsplit_once('[')) {
            Some((base, tag)) if tag.parse::<usize>().is_ok() => {
                if !grids.iter().any(|(b, _)| *b == base) {
                    grids.push((base, t0));
                }
            }
            Some((base, tag)) if tag.starts_with("tau=") => {
                let Ok(x) = tag["tau=".len()..].parse::<f64>() else {
                    continue;
                };
                let x = (x - t0) / (1.0 - t0);
                if x > 0.0 && x < 1.0 {
                    out.push((format!("{base}[{}]", place_tag(x, n_new)), *l));
                }
            }
            _ if row.contains(".initial.") => {}
            _ => out.push((row.clone(), *l)),
        }
    }
    for (base, t0) in grids {
        let Some(v) = m.grid(base) else { continue };
        let ratio = n_old as f64 * (1.0 - t0) / n_new as f64;
        for k in 0..=n_new {
            let at = n_old as f64 * t0 + k as f64 * ratio;
            let l = ratio * crate::pipeline::interpolate_grid(&v, at);
            if l != 0.0 {
                out.push((format!("{base}[{k}]"), l));
            }
        }
    }
    Multipliers {
        collocation_intervals: n_new,
        rows: out,
    }
}

/// The junction (old virtual time) a row of the parent's NLP is carried
/// with: its vehicle's for `{v}.*`, the earlier arrival's for a row of a
/// pair `name[a,b]...` (the smaller `tau0`: the same true time `at` is a
/// larger fraction of the shorter flight), `None` when a vehicle it reads
/// is not in the remainder or the row names none.
fn row_tau0(row: &str, tau0: &dyn Fn(&str) -> Option<f64>) -> Option<f64> {
    if let Some((v, _)) = row.split_once('.') {
        if !v.contains('[') {
            return tau0(v);
        }
    }
    let (_, rest) = row.split_once('[')?;
    let (pair, _) = rest.split_once(']')?;
    let (a, b) = pair.split_once(',')?;
    Some(tau0(a)?.min(tau0(b)?))
}

/// Derive the re-plan of `plan` (the parent's trajectories and, when known,
/// its multipliers) at `at` seconds after `events` ([`derive_after`]
/// without an anchor).
pub fn derive(
    scenario: &Scenario,
    plan: &[Trajectory],
    multipliers: Option<&Multipliers>,
    parent_sha256: &str,
    at: f64,
    events: &[Event],
) -> Result<Replan, CtpError> {
    derive_after(scenario, plan, multipliers, parent_sha256, at, events, None)
}

/// Derive the re-plan of `plan` at `at` after `events`, `carried` (parent
/// time) holding the parent's first aircraft against an earlier release
/// when the parent is itself the remainder after one
/// ([`crate::replan_release`]). An aircraft whose plan ends by `at` has
/// released at its planned arrival: it leaves the remainder, and the
/// timing of the others is re-derived from its release.
pub fn derive_after(
    scenario: &Scenario,
    plan: &[Trajectory],
    multipliers: Option<&Multipliers>,
    parent_sha256: &str,
    at: f64,
    events: &[Event],
    carried: Option<&Anchor>,
) -> Result<Replan, CtpError> {
    if !(at.is_finite() && at >= 0.0) {
        return Err(usage(format!(
            "--at {at}: the re-plan time must be a finite number of seconds >= 0"
        )));
    }
    let mut sc = scenario.clone();
    let (junction, trajs, released) = starts(&mut sc, plan, at)?;
    let mut junction = junction;
    let mut notes = Vec::new();
    for (i, e) in events.iter().enumerate() {
        apply(&mut sc, &mut junction, e, &mut notes)
            .map_err(|m| usage(format!("event {}: {m}", i + 1)))?;
    }
    let timing_event = events.iter().any(|e| matches!(e, Event::Timing { .. }));
    let anchor = resolve_timing(&mut sc, &released, carried, timing_event, at)
        .map_err(|m| usage(format!("the re-plan at t = {at} s: {m}")))?;
    sc.description = Some(format!(
        "re-plan of {} at t = {at} s after {} event(s)",
        scenario.name,
        events.len()
    ));
    sc.validate().map_err(|e| {
        usage(format!(
            "the re-plan at t = {at} s is not a valid mission: {e}"
        ))
    })?;
    let m = sc.discretization.control_points;
    let n_new = sc.discretization.collocation_intervals;
    let mut init = Vec::new();
    let mut exact = Vec::new();
    let pop_ups = pop_ups(events);
    for v in &sc.vehicles {
        let (t, tau0) = trajs
            .iter()
            .find(|(t, _)| t.name == v.name)
            .copied()
            .expect("remaining vehicles come from the plan");
        let rest = exact_remainder(t, tau0, at).map_err(|e| {
            usage(format!(
                "{}: the plan's remainder at t = {at} s: {e}",
                v.name
            ))
        })?;
        let mut start = exact_start(t, tau0, &rest, m).unwrap_or_else(|| remainder(t, tau0, at, m));
        crate::replan_start::clear_of(&mut start, &pop_ups);
        init.push(start);
        exact.push(rest);
    }
    let tau0 = |name: &str| {
        sc.vehicle_index(name)?;
        trajs
            .iter()
            .find(|(t, _)| t.name == name)
            .map(|(_, t0)| *t0)
    };
    let multipliers = multipliers.map(|mu| carry_remainder(mu, &tau0, n_new));
    let mut terms = crate::replan_cost::flown_terms(scenario, plan, &sc, at);
    terms.extend(anchor_terms(&sc, anchor.as_ref()));
    Ok(Replan {
        terms,
        record: ReplanRecord {
            parent_sha256: parent_sha256.to_string(),
            parent_scenario_sha256: scenario.content_hash(),
            at_s: at,
            events: events.to_vec(),
            released,
            anchor: carried.cloned(),
            notes: notes.clone(),
        },
        scenario: sc,
        init: Init {
            trajectories: init,
            multipliers,
        },
        junction,
        remainder: exact,
        anchor,
        notes,
    })
}

/// The threats and no-fly zones among `events`: the warm start is moved
/// out of them ([`crate::replan_start`]).
fn pop_ups(events: &[Event]) -> Vec<crate::replan_start::PopUp> {
    use crate::replan_start::PopUp;
    events
        .iter()
        .filter_map(|e| match e {
            Event::Threat { center, radius, .. } => Some(PopUp {
                center: *center,
                radius: *radius,
                cylinder: false,
            }),
            Event::NoFlyZone { center, radius, .. } => Some(PopUp {
                center: [center[0], center[1], 0.0],
                radius: *radius,
                cylinder: true,
            }),
            _ => None,
        })
        .collect()
}

/// Set `v`'s initial conditions to its planned state at `tau0`. A plan
/// holds its limits within the solve's feasibility tolerance, so a state
/// on a bound (speed at v_max, full bank) may lie a hair outside it: values
/// outside a limit by at most the check's tolerance ([`START_SLACK`] scaled
/// units) are put on the limit, so that the derived mission is valid; a
/// larger excess is left for the scenario's validation to name.
pub(crate) fn set_start(v: &mut Vehicle, t: &Trajectory, tau0: f64, l: &Limits, g: f64) {
    use ctp_model::scaling::{KM, SPEED};
    let s = t.state(tau0, g);
    let on = |x: f64, [lo, hi]: [f64; 2], unit: f64| {
        let tol = START_SLACK * unit;
        if x < lo && x >= lo - tol {
            lo
        } else if x > hi && x <= hi + tol {
            hi
        } else {
            x
        }
    };
    let deg = rad2deg(1.0);
    v.initial_position = [s.pos[0], s.pos[1], on(s.pos[2], l.h, KM)];
    v.initial_speed = on(s.v, l.v, SPEED);
    v.initial_gamma_deg = on(rad2deg(s.gamma), l.gamma_deg, deg);
    v.initial_heading_deg = rad2deg(s.psi);
    v.initial_controls = InitialControls {
        mu_deg: on(rad2deg(s.b.atan2(s.a)), l.mu_deg, deg),
        n_x: on(s.n_x, l.n_x, 1.0),
        n_h: on(s.a.hypot(s.b), l.n_h, 1.0),
    };
}

/// How far (scaled units: km, 100 m/s, rad, g) a planned state at the
/// junction may lie outside a limit and be put on it: the fine-grid
/// check's tolerance, within which the plan was verified.
pub const START_SLACK: f64 = 1e-5;

fn apply(
    sc: &mut Scenario,
    junction: &mut Vec<JunctionState>,
    e: &Event,
    notes: &mut Vec<String>,
) -> Result<(), String> {
    let vehicle = |sc: &Scenario, name: &str| {
        sc.vehicle_index(name)
            .ok_or_else(|| format!("no vehicle {name:?} in the plan (left: {})", names(sc)))
    };
    match e {
        Event::Threat {
            name,
            center,
            radius,
        } => {
            if sc.threats.iter().any(|t| &t.name == name) {
                return Err(format!("a threat called {name:?} exists already"));
            }
            sc.threats.push(Threat {
                name: name.clone(),
                center: *center,
                radius: *radius,
            });
        }
        Event::NoFlyZone {
            name,
            center,
            radius,
        } => {
            if sc.no_fly_zones.iter().any(|t| &t.name == name) {
                return Err(format!("a no-fly zone called {name:?} exists already"));
            }
            sc.no_fly_zones.push(NoFlyZone {
                name: name.clone(),
                center: *center,
                radius: *radius,
            });
        }
        Event::TargetMoved { target, position } => {
            let t = sc
                .targets
                .iter_mut()
                .find(|t| &t.name == target)
                .ok_or_else(|| format!("no target {target:?}"))?;
            t.position = *position;
        }
        Event::AircraftLost { vehicle: name } => {
            let j = vehicle(sc, name)?;
            sc.vehicles.remove(j);
            junction.retain(|s| &s.name != name);
            if sc.vehicles.is_empty() {
                return Err(format!(
                    "{name} was the last aircraft: nothing is left to plan"
                ));
            }
            if let Timing::Sequence { order, .. } = &mut sc.timing {
                order.retain(|o| o != name);
                if order.len() < 2 {
                    sc.timing = Timing::Simultaneous;
                }
            }
        }
        Event::Timing { timing } => sc.timing = timing.clone(),
        Event::MeasuredState {
            vehicle: name,
            position,
            speed,
            gamma_deg,
            heading_deg,
            controls,
        } => {
            let j = vehicle(sc, name)?;
            let mut s = crate::replan_start::Start {
                position: *position,
                speed: *speed,
                gamma_deg: *gamma_deg,
                controls: controls
                    .clone()
                    .unwrap_or_else(|| sc.vehicles[j].initial_controls.clone()),
            };
            notes.extend(crate::replan_start::onto_limits(sc, name, &mut s));
            let v = &mut sc.vehicles[j];
            v.initial_position = s.position;
            v.initial_speed = s.speed;
            v.initial_gamma_deg = s.gamma_deg;
            v.initial_heading_deg = *heading_deg;
            v.initial_controls = s.controls;
            let st = measured_kinematics(v, sc.gravity);
            if let Some(s) = junction.iter_mut().find(|s| &s.name == name) {
                *s = st;
            }
        }
    }
    Ok(())
}

fn names(sc: &Scenario) -> String {
    sc.vehicles
        .iter()
        .map(|v| v.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Position, velocity and acceleration of a vehicle's initial conditions
/// (eqs 14-15: v' = g (n_x - sin gamma), gamma' = g (n_h cos mu - cos
/// gamma) / v, psi' = g n_h sin mu / (v cos gamma)).
pub fn measured_kinematics(v: &Vehicle, g: f64) -> JunctionState {
    let (sp, ga, ps) = (
        v.initial_speed,
        v.initial_gamma_rad(),
        v.initial_heading_rad(),
    );
    let c = &v.initial_controls;
    let mu = c.mu_rad();
    let dv = g * (c.n_x - ga.sin());
    let dga = g * (c.n_h * mu.cos() - ga.cos()) / sp;
    let dps = g * c.n_h * mu.sin() / (sp * ga.cos());
    let dir = [ga.cos() * ps.cos(), ga.cos() * ps.sin(), ga.sin()];
    let d_dir = [
        -ga.sin() * ps.cos() * dga - ga.cos() * ps.sin() * dps,
        -ga.sin() * ps.sin() * dga + ga.cos() * ps.cos() * dps,
        ga.cos() * dga,
    ];
    JunctionState {
        name: v.name.clone(),
        position: v.initial_position,
        velocity: dir.map(|d| sp * d),
        acceleration: std::array::from_fn(|i| dv * dir[i] + sp * d_dir[i]),
    }
}

/// How well a re-plan joins its parent: the largest relative mismatch of
/// position, velocity and acceleration at the junction over the aircraft
/// (`|new - old| / max(|old|, 1)` in each, true time).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JunctionReport {
    /// Position, relative.
    pub position: f64,
    /// Velocity, relative.
    pub velocity: f64,
    /// Acceleration, relative.
    pub acceleration: f64,
    /// The vehicle with the largest of the three.
    pub worst_vehicle: String,
}

impl JunctionReport {
    /// The largest of the three mismatches.
    pub fn max(&self) -> f64 {
        self.position.max(self.velocity).max(self.acceleration)
    }
}

/// Compare the new plan's start with the junction states.
pub fn junction(junction: &[JunctionState], new: &[Trajectory]) -> JunctionReport {
    let rel = |a: &[f64; 3], b: &[f64; 3]| {
        let d = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
        d / b.iter().map(|x| x * x).sum::<f64>().sqrt().max(1.0)
    };
    let mut r = JunctionReport::default();
    let mut worst = -1.0;
    for s in junction {
        let Some(t) = new.iter().find(|t| t.name == s.name) else {
            continue;
        };
        let (p, v, a) = kinematics(t, 0.0);
        let e = [
            rel(&p, &s.position),
            rel(&v, &s.velocity),
            rel(&a, &s.acceleration),
        ];
        r.position = r.position.max(e[0]);
        r.velocity = r.velocity.max(e[1]);
        r.acceleration = r.acceleration.max(e[2]);
        let m = e.iter().copied().fold(0.0, f64::max);
        if m > worst {
            worst = m;
            r.worst_vehicle = s.name.clone();
        }
    }
    r
}

/// A re-plan's result: the derived problem, the pipeline's report, the
/// junction, and whether the parent's remainder still met the derived
/// mission (its check, before any solve).
#[derive(Debug)]
pub struct ReplanReport {
    /// The derived problem.
    pub replan: Replan,
    /// The solve of the remainder.
    pub report: SolveReport,
    /// How the new plan joins the parent.
    pub junction: JunctionReport,
    /// The parent's remainder checked against the derived mission.
    pub parent_remainder: CheckReport,
}

impl ReplanReport {
    /// The new plan as a solution file ([`crate::output::solution_file`])
    /// with the keys a re-plan adds: `replan` (the [`ReplanRecord`]),
    /// `junction` and `parent_remainder_holds`.
    pub fn solution_file(&self) -> ctp_model::solution::SolutionFile {
        let mut file = crate::output::solution_file(&self.report);
        let value = |v: serde_json::Result<serde_json::Value>| v.unwrap_or_default();
        file.extra.insert(
            "replan".into(),
            value(serde_json::to_value(&self.replan.record)),
        );
        file.extra.insert(
            "junction".into(),
            value(serde_json::to_value(&self.junction)),
        );
        file.extra.insert(
            "parent_remainder_holds".into(),
            serde_json::Value::Bool(self.parent_remainder.holds()),
        );
        file
    }
}

/// Re-plan: derive the remainder's problem, check the parent's remainder
/// against it, and solve it warm-started through the whole pipeline
/// (`opts.init` is replaced by the remainder; multiresolution is skipped:
/// the remainder is already a good start; the refinement tolerance is the
/// check's unless `opts` sets one). The check of the parent's remainder
/// runs on a second thread beside the solve (it reads neither the solve
/// nor its result); its line comes after the solve's.
pub fn replan(
    replan: Replan,
    opts: &SolveOptions,
    on_stage: &mut dyn FnMut(&str),
) -> Result<ReplanReport, CtpError> {
    let mut o = SolveOptions {
        init: Some(replan.init.clone()),
        multiresolution: false,
        ..opts.clone()
    };
    o.terms.extend(replan.terms.clone());
    let p4 = problem4(&replan.scenario, &o)?;
    let mut copt = CheckOptions::for_mission(&p4.mission);
    copt.collocation_intervals = p4.discretization.collocation_intervals;
    // the refinement adds rows where the check would fail, no more (the
    // default, the backend's feasibility tolerance, spends rounds on dips
    // between collocation points along a bound that the check accepts)
    o.refine_tolerance = o.refine_tolerance.or(Some(copt.tolerance));
    let (parent_remainder, report) = std::thread::scope(|s| {
        let parent = s.spawn(|| check_terms(&p4.mission, &p4.terms, &replan.remainder, &copt));
        let report = solve_with(&replan.scenario, &o, on_stage);
        // a panic of the check is the caller's, as on one thread
        let parent = parent
            .join()
            .unwrap_or_else(|e| std::panic::resume_unwind(e));
        (parent, report)
    });
    on_stage(&if parent_remainder.holds() {
        "the parent's remainder meets the new mission".to_string()
    } else {
        format!(
            "the parent's remainder violates {} row(s) of the new mission",
            parent_remainder.violations.len()
        )
    });
    let report = report?;
    let junction = junction(&replan.junction, &report.trajectories);
    Ok(ReplanReport {
        replan,
        report,
        junction,
        parent_remainder,
    })
}

/// Re-derive a re-planned file's scenario from its [`ReplanRecord`] and its
/// parent (`parent_bytes`, the parent file as read; `parent_plan` its
/// trajectories), refusing a parent whose SHA-256 or scenario hash is not
/// the record's.
pub fn check_replan(
    scenario: &Scenario,
    record: &ReplanRecord,
    parent_bytes: &[u8],
    parent_plan: &[Trajectory],
) -> Result<Replan, CtpError> {
    let sha = file_sha256(parent_bytes);
    if sha != record.parent_sha256 {
        return Err(usage(format!(
            "the parent plan's SHA-256 is {sha}, the re-plan was made from {}",
            record.parent_sha256
        )));
    }
    if scenario.content_hash() != record.parent_scenario_sha256 {
        return Err(usage(format!(
            "the scenario's content hash is {}, the re-plan's parent was solved for {}",
            scenario.content_hash(),
            record.parent_scenario_sha256
        )));
    }
    derive_after(
        scenario,
        parent_plan,
        None,
        &sha,
        record.at_s,
        &record.events,
        record.anchor.as_ref(),
    )
}
