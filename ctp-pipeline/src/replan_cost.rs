//! The objective of a re-plan: the mission's (eq 23) over the whole
//! flight, with the part already flown fixed.
//!
//! A re-plan at `t = at` solves the remainder as a mission of its own
//! ([`crate::replan`]): its built-in time cost is `w_t T'_j / Gamma'_j` with
//! `Gamma'_j` measured from the junction, and its radar cost the mean
//! detection over the remainder. Two terms make that the parent mission's
//! objective of the whole flight, `T_j = at + T'_j`:
//!
//! * [`FlownTime`] (`J_t.flown`, a duration cost) adds
//!   `w_t (at + T') / Gamma_j - w_t T' / Gamma'_j`, so the time cost is the
//!   whole flight's over the parent's `Gamma_j` (eq 10);
//! * [`FlownRadar`] (`J_prd.flown`, a running cost) adds
//!   `w_r at (A_j - PRD) / (at + T')` at each point, whose integral over the
//!   remainder turns the remainder's mean `B` into the whole flight's mean
//!   detection `(at A_j + T' B) / (at + T')` (eq 11: `(1/T) int PRD dt`),
//!   with `A_j` the mean over the flown part of the parent plan.
//!
//! The flown part is a constant, so a re-plan without events has the
//! parent's remainder as its optimum (Bellman's principle of optimality, up
//! to the discretization): warm-started there, it converges in a step or
//! two, and a re-plan's J compares with its parent's.

use ctp_autodiff::{Out, Scalar};
use ctp_model::declare::{
    vehicle_term, Duration, Kind, PositionTime, Row, TermSet, VehicleAt, VehicleTerm,
};
use ctp_model::scenario::Scenario;
use ctp_model::terms::{prd, Radar};
use ctp_model::{Mission, Trajectory};

/// `w_t (at + T') / Gamma_j - w_t T' / Gamma'_j` (see the module).
#[derive(Clone, Debug)]
pub struct FlownTime {
    /// w_t.
    pub weight: f64,
    /// The re-plan's time into the mission, s.
    pub at: f64,
    /// The parent mission's Gamma_j per vehicle of the remainder, s.
    pub gamma_s: Vec<f64>,
    /// The remainder's Gamma'_j (from the junction), s.
    pub remainder_gamma_s: Vec<f64>,
}

impl VehicleTerm for FlownTime {
    type Inputs = Duration;
    fn name(&self) -> &str {
        "J_t.flown"
    }
    fn kind(&self) -> Kind {
        Kind::DurationCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("J_t.flown")]
    }
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let whole = (s.duration + self.at) * (self.weight / self.gamma_s[j]);
        out.set(
            0,
            whole - s.duration * (self.weight / self.remainder_gamma_s[j]),
        );
    }
}

/// `w_r at (A_j - PRD) / (at + T')` at each point (see the module).
#[derive(Clone, Debug)]
pub struct FlownRadar {
    /// w_r.
    pub weight: f64,
    /// The re-plan's time into the mission, s.
    pub at: f64,
    /// A_j: the mean detection probability over the flown part, per
    /// vehicle of the remainder.
    pub flown_mean: Vec<f64>,
    /// The radars.
    pub radars: Vec<Radar>,
}

impl VehicleTerm for FlownRadar {
    type Inputs = PositionTime;
    fn name(&self) -> &str {
        "J_prd.flown"
    }
    fn kind(&self) -> Kind {
        Kind::RunningCost
    }
    fn rows(&self, _j: usize) -> Vec<Row> {
        vec![Row::cost("J_prd.flown")]
    }
    fn eval<S: Scalar>(&self, j: usize, s: &VehicleAt<S>, out: &mut Out<'_, S>) {
        let gap = -prd(&s.pos, &self.radars) + self.flown_mean[j];
        out.set(0, gap * (self.weight * self.at) / (s.duration + self.at));
    }
}

/// Intervals per unit of virtual time of the trapezoid that averages the
/// detection over the flown part (the fine grid of a 100-interval grid).
const FLOWN_SAMPLES: f64 = 2000.0;

/// The mean detection probability of `t` over `tau in [0, tau0]` (the
/// trapezoid rule on at least 20 intervals).
fn flown_mean(t: &Trajectory, tau0: f64, radars: &[Radar]) -> f64 {
    let n = ((FLOWN_SAMPLES * tau0).ceil() as usize).max(20);
    let f = |i: usize| prd(&t.spline.eval(tau0 * i as f64 / n as f64).p, radars);
    let inner: f64 = (1..n).map(f).sum();
    (inner + 0.5 * (f(0) + f(n))) / n as f64
}

/// The terms that make the objective of `derived` (the remainder at `at`
/// of `parent`, flown along `plan`) the parent mission's over the whole
/// flight; none at `at = 0`.
pub fn flown_terms(parent: &Scenario, plan: &[Trajectory], derived: &Scenario, at: f64) -> TermSet {
    let mut t = TermSet::default();
    if at <= 0.0 {
        return t;
    }
    let ms = Mission::from_scenario(derived);
    let parent_index = |name: &str| parent.vehicle_index(name).expect("a vehicle of the parent");
    let [wt, wr, _] = ms.weights;
    t.vehicle.push(vehicle_term(FlownTime {
        weight: wt,
        at,
        gamma_s: ms
            .vehicles
            .iter()
            .map(|v| parent.gamma(parent_index(&v.name)))
            .collect(),
        remainder_gamma_s: ms.vehicles.iter().map(|v| v.gamma_s).collect(),
    }));
    let radars = ms.radar_models();
    if !radars.is_empty() && wr != 0.0 {
        let flown_mean = ms
            .vehicles
            .iter()
            .map(|v| {
                let p = plan.iter().find(|p| p.name == v.name).expect("planned");
                flown_mean(p, at / p.duration, &radars)
            })
            .collect();
        t.vehicle.push(vehicle_term(FlownRadar {
            weight: wr,
            at,
            flown_mean,
            radars,
        }));
    }
    t
}
