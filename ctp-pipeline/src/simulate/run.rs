//! The loop of [`simulate`]: integrate to the next re-plan time, re-plan,
//! repeat until every aircraft has released (see the module docs of
//! [`super`]).

use super::disturbance::AircraftDisturbance;
use super::flown::{miss_distance, Monitor, PopUp};
use super::margin::Measured;
use super::{Flight, PlanRecord, ReplanLog, SimOptions, SimReport, TimedEvent, RECORD_EVERY};
use crate::pipeline::{solve, Multipliers, SolveReport};
use crate::replan::{derive_after, replan, Anchor, Event};
use crate::CtpError;
use ctp_model::flatness::{dynamics, rk4_step, wrap_angle, Controls, FlatState, State};
use ctp_model::mission::Limits;
use ctp_model::scenario::{Scenario, Timing};
use ctp_model::solution::VehicleSolution;
use ctp_model::{Mission, Trajectory};
use std::time::Instant;

/// One aircraft in flight.
struct Craft {
    x: State,
    /// Time of `x`, s.
    t: f64,
    dist: AircraftDisturbance,
    flight: Flight,
    done: bool,
}

struct Sim<'a> {
    opts: &'a SimOptions,
    g: f64,
    limits: Limits,
    /// The mission as given (the flight is judged against it).
    base: Scenario,
    /// The mission the plans are made for: tightened by the margins, with
    /// the events of the last successful re-plan.
    sc: Scenario,
    plan: Vec<Trajectory>,
    t0: f64,
    /// The plan in force holds its first aircraft against an earlier
    /// release (its time, [`crate::replan_release`]).
    anchor: Option<Anchor>,
    /// The mission's timing over every aircraft, released ones included
    /// (the scenario's, or the last applied `timing` event's): the
    /// arrival-time error is judged on it.
    timing: Timing,
    multipliers: Option<Multipliers>,
    crafts: Vec<Craft>,
    monitor: Monitor,
    pending: Vec<Event>,
    solves: Vec<ReplanLog>,
    plans: Vec<PlanRecord>,
    /// Target positions from their move's time on.
    targets: Vec<(f64, String, [f64; 3])>,
    steps: usize,
}

fn usage(m: String) -> CtpError {
    CtpError::Usage(m)
}

fn check_options(opts: &SimOptions) -> Result<(), CtpError> {
    if let Some(e) = opts.replan_every_s {
        if !(e.is_finite() && e > 0.0) {
            return Err(usage(format!(
                "--replan-every {e}: must be a number of seconds > 0"
            )));
        }
    }
    if !(opts.step_s.is_finite() && opts.step_s > 0.0 && opts.step_s <= 1.0) {
        return Err(usage(format!(
            "--step {}: the integration step must be in (0, 1] s",
            opts.step_s
        )));
    }
    opts.margin
        .validate()
        .map_err(|e| usage(format!("--margin: {e}")))?;
    opts.disturbance
        .validate()
        .map_err(|e| usage(format!("--disturbance: {e}")))?;
    for (i, e) in opts.events.iter().enumerate() {
        if !(e.at_s.is_finite() && e.at_s > 0.0) {
            return Err(usage(format!(
                "event {}: at = {}: must be a number of seconds > 0",
                i + 1,
                e.at_s
            )));
        }
    }
    Ok(())
}

fn plan_record(index: usize, t0: f64, plan: &[Trajectory]) -> PlanRecord {
    PlanRecord {
        index,
        t0_s: t0,
        vehicles: plan
            .iter()
            .map(|t| {
                VehicleSolution::new(
                    t.name.clone(),
                    t.duration,
                    3,
                    t.spline.knots.as_slice().to_vec(),
                    t.spline.control_points.clone(),
                )
            })
            .collect(),
    }
}

fn solve_log(index: usize, t: f64, trigger: &str, r: &SolveReport) -> ReplanLog {
    ReplanLog {
        index,
        t_s: t,
        trigger: trigger.into(),
        events: Vec::new(),
        latency_s: 0.0,
        drift_m: None,
        iterations: r.iterations(),
        status: r.status.to_string(),
        verified: r.success(),
        objective: r.check.objective.is_finite().then_some(r.check.objective),
        junction: None,
        previous_holds: None,
        message: if r.success() {
            r.verdict()
        } else {
            format!("{}; {}", r.verdict(), r.failure_cause(3))
        },
        kept_previous: false,
    }
}

/// The plan's controls at a flat state with the noise `(n_x, n_h, mu)`
/// added; `n_x` and `n_h` saturate at the limits (exactly the plan's
/// controls without noise).
fn applied(s: &FlatState<f64>, noise: [f64; 3], lim: &Limits) -> Controls {
    if noise == [0.0; 3] {
        return Controls {
            a: s.a,
            n_x: s.n_x,
            b: s.b,
        };
    }
    let n_h = (s.a.hypot(s.b) + noise[1]).clamp(lim.n_h[0], lim.n_h[1]);
    let mu = s.b.atan2(s.a) + noise[2];
    let n_x = (s.n_x + noise[0]).clamp(lim.n_x[0], lim.n_x[1]);
    Controls::from_mu(mu, n_x, n_h)
}

/// Move each warm-start trajectory onto its aircraft's measured position:
/// the offset from the planned start is added in full to the first three
/// control points (the start's velocity and acceleration unchanged), and
/// fades out by a raised cosine to none on the last three (the planned
/// release unchanged).
fn shift_start(init: &mut [Trajectory], measured: &[Measured]) {
    for t in init {
        let Some(p) = measured
            .iter()
            .find(|m| m.name == t.name)
            .map(|m| m.position)
        else {
            continue;
        };
        let cps = &mut t.spline.control_points;
        let m = cps.len();
        if m < 7 {
            continue;
        }
        let d: [f64; 3] = std::array::from_fn(|c| p[c] - cps[0][c]);
        for (i, q) in cps.iter_mut().enumerate() {
            let s = ((i as f64 - 2.0) / (m as f64 - 5.0)).clamp(0.0, 1.0);
            let w = 0.5 * (1.0 + (std::f64::consts::PI * s).cos());
            for c in 0..3 {
                q[c] += w * d[c];
            }
        }
    }
}

/// Run the closed loop on `scenario` (see the module docs of [`super`]);
/// `on_solve` sees each solve's log as it is made.
pub fn simulate(
    scenario: &Scenario,
    opts: &SimOptions,
    on_solve: &mut dyn FnMut(&ReplanLog),
) -> Result<SimReport, CtpError> {
    check_options(opts)?;
    let start = Instant::now();
    let planned = opts.margin.tighten(scenario);
    planned.validate().map_err(|e| {
        usage(format!(
            "the mission tightened by the planning margins is not valid: {e}"
        ))
    })?;
    let first = solve(&planned, &opts.solve)?;
    let mut log = solve_log(0, 0.0, "plan", &first);
    log.latency_s = start.elapsed().as_secs_f64();
    let end = first
        .trajectories
        .iter()
        .map(|t| t.duration)
        .fold(0.0, f64::max);
    for (i, e) in opts.events.iter().enumerate() {
        if e.at_s >= end {
            return Err(usage(format!(
                "event {}: at = {} s is beyond the mission (the last planned release is at {end:.3} s)",
                i + 1,
                e.at_s
            )));
        }
    }
    on_solve(&log);
    let mut sim = Sim::new(scenario, planned, opts, first, log)?;
    sim.run(on_solve);
    Ok(sim.finish(scenario))
}

impl<'a> Sim<'a> {
    fn new(
        sc: &Scenario,
        planned: Scenario,
        opts: &'a SimOptions,
        first: SolveReport,
        log: ReplanLog,
    ) -> Result<Self, CtpError> {
        let mission = Mission::from_scenario(sc);
        let mut popups = Vec::new();
        let mut targets = Vec::new();
        for e in &opts.events {
            match &e.event {
                Event::Threat {
                    name,
                    center,
                    radius,
                } => popups.push((e.at_s, PopUp::Threat(name.clone(), *center, *radius))),
                Event::NoFlyZone {
                    name,
                    center,
                    radius,
                } => popups.push((e.at_s, PopUp::Zone(name.clone(), *center, *radius))),
                Event::TargetMoved { target, position } => {
                    targets.push((e.at_s, target.clone(), *position))
                }
                _ => {}
            }
        }
        let crafts = sc
            .vehicles
            .iter()
            .enumerate()
            .map(|(j, v)| Craft {
                x: [
                    v.initial_position[0],
                    v.initial_position[1],
                    v.initial_position[2],
                    v.initial_speed,
                    v.initial_gamma_rad(),
                    v.initial_heading_rad(),
                ],
                t: 0.0,
                dist: AircraftDisturbance::new(&opts.disturbance, opts.seed, j),
                flight: Flight {
                    name: v.name.clone(),
                    ..Flight::default()
                },
                done: false,
            })
            .collect();
        let mut sim = Sim {
            opts,
            g: sc.gravity,
            limits: mission.limits.clone(),
            base: sc.clone(),
            sc: planned,
            plans: vec![plan_record(0, 0.0, &first.trajectories)],
            multipliers: Some(first.multipliers.clone()),
            plan: first.trajectories,
            t0: 0.0,
            anchor: None,
            timing: sc.timing.clone(),
            crafts,
            monitor: Monitor::new(&mission, &popups),
            pending: Vec::new(),
            solves: vec![log],
            targets,
            steps: 0,
        };
        for j in 0..sim.crafts.len() {
            sim.record(j);
            let c = &sim.crafts[j];
            let (p, v, ga) = ([c.x[0], c.x[1], c.x[2]], c.x[3], c.x[4]);
            sim.monitor.observe(j, 0.0, p, v, ga);
        }
        let pos = sim.positions_at(0.0);
        sim.monitor.observe_pairs(0.0, &pos);
        Ok(sim)
    }

    fn trajectory(&self, name: &str) -> Option<&Trajectory> {
        self.plan.iter().find(|t| t.name == name)
    }

    /// Release time of craft `j` under the plan in force.
    fn release(&self, j: usize) -> f64 {
        let name = &self.crafts[j].flight.name;
        self.trajectory(name)
            .map_or(self.crafts[j].t, |t| self.t0 + t.duration)
    }

    fn flying(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.crafts.len()).filter(|&j| !self.crafts[j].done)
    }

    fn positions_at(&self, t: f64) -> Vec<Option<[f64; 3]>> {
        self.crafts
            .iter()
            .map(|c| (c.t == t && c.flight.lost_s.is_none()).then(|| [c.x[0], c.x[1], c.x[2]]))
            .collect()
    }

    fn run(&mut self, on_solve: &mut dyn FnMut(&ReplanLog)) {
        let mut events: Vec<TimedEvent> = self.opts.events.clone();
        events.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let mut next_event = 0;
        let mut k = 1usize;
        let mut t = 0.0;
        loop {
            let flying: Vec<usize> = self.flying().collect();
            if flying.is_empty() {
                break;
            }
            let end = flying.iter().map(|&j| self.release(j)).fold(0.0, f64::max);
            let first = flying
                .iter()
                .map(|&j| self.release(j))
                .fold(f64::INFINITY, f64::min);
            let periodic = self.opts.replan_every_s.and_then(|e| {
                while (k as f64) * e <= t {
                    k += 1;
                }
                let tp = k as f64 * e;
                (tp < first - 0.5 * e).then_some(tp)
            });
            let event_t = events.get(next_event).map(|e| e.at_s);
            let next = match (periodic, event_t) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            // with periodic re-plans, fly to the next release at most: the
            // periods resume for the aircraft still flying
            let horizon = if self.opts.replan_every_s.is_some() {
                first
            } else {
                end
            };
            let tb = next.map_or(horizon, |n| n.min(end));
            self.integrate(t, tb);
            t = tb;
            let Some(n) = next.filter(|&n| n <= t) else {
                continue;
            };
            let mut now = Vec::new();
            while next_event < events.len() && events[next_event].at_s <= n {
                now.push(self.opts.margin.tighten_event(&events[next_event].event));
                next_event += 1;
            }
            if periodic.is_some_and(|p| p <= n) {
                k += 1;
            }
            let trigger = if now.is_empty() { "every" } else { "event" };
            let log = self.replan(t, trigger, now);
            on_solve(&log);
            self.solves.push(log);
        }
        // events after every release
        for e in &events[next_event..] {
            let log = ReplanLog {
                index: self.solves.len(),
                t_s: e.at_s,
                trigger: "event".into(),
                events: vec![e.event.clone()],
                latency_s: 0.0,
                drift_m: None,
                iterations: 0,
                status: "not_applied".into(),
                verified: false,
                objective: None,
                junction: None,
                previous_holds: None,
                message: "every aircraft had released or was lost before the event".into(),
                kept_previous: true,
            };
            on_solve(&log);
            self.solves.push(log);
        }
    }

    /// Integrate every flying aircraft from `ta` to `tb` in equal steps of
    /// at most the step size.
    fn integrate(&mut self, ta: f64, tb: f64) {
        if tb <= ta {
            return;
        }
        let n = ((tb - ta) / self.opts.step_s).ceil().max(1.0) as usize;
        let dt = (tb - ta) / n as f64;
        for i in 0..n {
            let t = ta + i as f64 * dt;
            let t1 = if i + 1 == n {
                tb
            } else {
                ta + (i + 1) as f64 * dt
            };
            self.steps += 1;
            let last = i + 1 == n;
            for j in self.flying().collect::<Vec<_>>() {
                self.step_craft(j, t, t1, last);
            }
            let pos = self.positions_at(t1);
            self.monitor.observe_pairs(t1, &pos);
        }
    }

    fn step_craft(&mut self, j: usize, t: f64, t1: f64, last: bool) {
        let release = self.release(j);
        let h = t1.min(release) - t;
        let (g, t0) = (self.g, self.t0);
        let name = self.crafts[j].flight.name.clone();
        if h > 0.0 {
            let traj = self
                .trajectory(&name)
                .expect("a flying aircraft has a plan");
            let c = &self.crafts[j];
            let (noise, wind) = (c.dist.noise(), c.dist.wind());
            let lim = &self.limits;
            let f = |time: f64, x: &State| {
                let tau = ((time - t0) / traj.duration).clamp(0.0, 1.0);
                let u = applied(&traj.state(tau, g), noise, lim);
                let mut d = dynamics(x, &u, g);
                for i in 0..3 {
                    d[i] += wind[i];
                }
                d
            };
            let x = rk4_step(&c.x, t, h, &f);
            let c = &mut self.crafts[j];
            c.x = x;
            c.t = t1.min(release);
            c.dist.advance(h, x[3]);
            self.monitor.observe(j, c.t, [x[0], x[1], x[2]], x[3], x[4]);
        }
        let released = t1 >= release - 1e-9;
        if released || last || self.steps.is_multiple_of(RECORD_EVERY) {
            self.record(j);
        }
        if released {
            self.release_craft(j, release);
        }
    }

    fn record(&mut self, j: usize) {
        let c = &mut self.crafts[j];
        let f = &mut c.flight;
        if f.t.last() == Some(&c.t) {
            return;
        }
        f.t.push(c.t);
        f.position.push([c.x[0], c.x[1], c.x[2]]);
        f.v.push(c.x[3]);
        f.gamma_deg.push(c.x[4].to_degrees());
        f.psi_deg.push(wrap_angle(c.x[5]).to_degrees());
        f.wind.push(c.dist.wind());
    }

    fn release_craft(&mut self, j: usize, t: f64) {
        let target_name = self
            .sc
            .vehicles
            .iter()
            .find(|v| v.name == self.crafts[j].flight.name)
            .map(|v| v.target.clone());
        let mut target = target_name.as_ref().and_then(|n| {
            self.sc
                .targets
                .iter()
                .find(|x| &x.name == n)
                .map(|x| x.position)
        });
        for (at, name, p) in &self.targets {
            if *at <= t && Some(name) == target_name.as_ref() {
                target = Some(*p);
            }
        }
        let c = &mut self.crafts[j];
        let [_, _, _, v, ga, ps] = c.x;
        let w = c.dist.wind();
        let vel = [
            v * ga.cos() * ps.cos() + w[0],
            v * ga.cos() * ps.sin() + w[1],
            v * ga.sin() + w[2],
        ];
        c.flight.release_s = Some(t);
        c.flight.miss_m =
            target.and_then(|tg| miss_distance([c.x[0], c.x[1], c.x[2]], vel, tg, self.g));
        c.done = true;
    }
}

impl Sim<'_> {
    /// Re-plan at `t` after the events `now` (and those a failed re-plan
    /// left pending), from the measured states.
    fn replan(&mut self, t: f64, trigger: &str, now: Vec<Event>) -> ReplanLog {
        let started = Instant::now();
        for e in &now {
            if let Event::AircraftLost { vehicle } = e {
                if let Some(c) = self.crafts.iter_mut().find(|c| &c.flight.name == vehicle) {
                    if !c.done {
                        c.done = true;
                        c.flight.lost_s = Some(t);
                    }
                }
            }
        }
        self.pending.extend(now);
        let mut events = self.pending.clone();
        let m = self.sc.discretization.control_points;
        let mut measured = Vec::new();
        for j in self.flying().collect::<Vec<_>>() {
            let c = &self.crafts[j];
            let Some(traj) = self.trajectory(&c.flight.name) else {
                continue;
            };
            let s = traj.state(((t - self.t0) / traj.duration).clamp(0.0, 1.0), self.g);
            let planned = ctp_model::scenario::InitialControls {
                mu_deg: s.b.atan2(s.a).to_degrees(),
                n_x: s.n_x,
                n_h: s.a.hypot(s.b),
            };
            let span = (self.t0 + traj.duration - t).max(0.0) / (m.max(4) - 3) as f64;
            let ms = Measured::new(
                &c.flight.name,
                &c.x,
                &planned,
                span,
                self.g,
                &self.sc.limits,
            );
            measured.push((j, ms, planned));
        }
        let mut sc = self.sc.clone();
        let ms: Vec<Measured> = measured.iter().map(|m| m.1.clone()).collect();
        let relaxed = super::margin::relax(&mut sc, &self.base, &self.opts.margin, &ms);
        let mut notes = Vec::new();
        let mut starts = ms.clone();
        for (j, _, planned) in measured {
            let c = &self.crafts[j];
            let (e, n) = super::start::measured_start(&sc, &c.flight.name, &c.x, planned);
            if let Event::MeasuredState { position, .. } = &e {
                if let Some(m) = starts.iter_mut().find(|m| m.name == c.flight.name) {
                    m.position = *position;
                }
            }
            events.push(e);
            notes.extend(n);
        }
        let measured = ms;
        let now_t = t;
        let drift = measured
            .iter()
            .filter_map(|ms| {
                let (n, p) = (&ms.name, ms.position);
                let t = self.trajectory(n)?;
                let q = t
                    .spline
                    .eval(((now_t - self.t0) / t.duration).clamp(0.0, 1.0))
                    .p;
                Some((0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>().sqrt())
            })
            .fold(0.0, f64::max);
        let index = self.solves.len();
        let parent = format!("simulate:plan-{}", self.plans.last().map_or(0, |p| p.index));
        let res = derive_after(
            &sc,
            &self.plan,
            self.multipliers.as_ref(),
            &parent,
            t - self.t0,
            &events,
            self.anchor.as_ref(),
        )
        .and_then(|mut rp| {
            shift_start(&mut rp.init.trajectories, &starts);
            replan(rp, &self.opts.solve, &mut |_| {})
        });
        let latency = started.elapsed().as_secs_f64();
        let mut log = ReplanLog {
            index,
            t_s: t,
            trigger: trigger.into(),
            events: self.pending.clone(),
            latency_s: latency,
            drift_m: Some(drift),
            iterations: 0,
            status: "error".into(),
            verified: false,
            objective: None,
            junction: None,
            previous_holds: None,
            message: String::new(),
            kept_previous: true,
        };
        match res {
            Ok(rr) => {
                let ok = rr.report.success();
                log = ReplanLog {
                    latency_s: latency,
                    drift_m: Some(drift),
                    events: log.events,
                    junction: Some(rr.junction.max()),
                    previous_holds: Some(rr.parent_remainder.holds()),
                    kept_previous: !ok,
                    ..solve_log(index, t, trigger, &rr.report)
                };
                if ok {
                    for e in &self.pending {
                        if let Event::Timing { timing } = e {
                            self.timing = timing.clone();
                        }
                    }
                    self.anchor = rr.replan.anchor;
                    let mut next = rr.replan.scenario;
                    super::margin::restore(&mut next, &self.sc);
                    self.sc = next;
                    self.plan = rr.report.trajectories;
                    self.multipliers = Some(rr.report.multipliers);
                    self.t0 = t;
                    self.pending.clear();
                    self.plans.push(plan_record(index, t, &self.plan));
                }
            }
            Err(e) => log.message = format!("{e} (the plan in force started at t = {} s)", self.t0),
        }
        if !relaxed.is_empty() {
            log.message = format!("{} ({})", log.message, relaxed.join("; "));
        }
        if !notes.is_empty() {
            log.message = format!(
                "{} (measured beyond the mission's limits, the start put on them: {})",
                log.message,
                notes.join("; ")
            );
        }
        if log.kept_previous {
            log.message = format!("the previous plan stays in force: {}", log.message);
        }
        log
    }

    fn finish(mut self, scenario: &Scenario) -> SimReport {
        for j in 0..self.crafts.len() {
            self.record(j);
        }
        let flights: Vec<Flight> = self.crafts.into_iter().map(|c| c.flight).collect();
        let released = |name: &str| {
            flights
                .iter()
                .find(|f| f.name == name)
                .and_then(|f| f.release_s)
        };
        let arrival_spread_s = match &self.timing {
            Timing::Simultaneous => {
                let ts: Vec<f64> = flights.iter().filter_map(|f| f.release_s).collect();
                let lo = ts.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (!ts.is_empty()).then_some(hi - lo)
            }
            Timing::Sequence {
                order,
                interval_s,
                tight,
            } => {
                let ts: Vec<f64> = order.iter().filter_map(|n| released(n)).collect();
                let err = |w: &[f64]| {
                    let d = w[1] - w[0] - interval_s;
                    if *tight {
                        d.abs()
                    } else {
                        (-d).max(0.0)
                    }
                };
                ts.windows(2).map(err).reduce(f64::max)
            }
        };
        SimReport {
            scenario: scenario.name.clone(),
            disturbance: self.opts.disturbance.label(),
            seed: self.opts.seed,
            step_s: self.opts.step_s,
            margin: self.opts.margin,
            solves: self.solves,
            plans: self.plans,
            check: self.monitor.finish(scenario.safety_radius),
            flights,
            arrival_spread_s,
        }
    }
}
