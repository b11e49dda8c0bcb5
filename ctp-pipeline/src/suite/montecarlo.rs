//! Monte Carlo suites: the `simulate` section of a suite spec runs the
//! closed loop of [`crate::simulate`] over seeds and disturbance levels,
//! one run per (scenario, disturbance, seed, backend); each record carries
//! a [`SimSummary`], and the report gives, per scenario, disturbance and
//! backend, the distributions (min, 5th percentile, median, 95th
//! percentile, max) of the arrival-time error, the minimum separation
//! flown, the miss distance at release and the re-plan latency.

use super::record::Record;
use super::spec::{scenario_hash, spec_err, Run, RunSettings, Source};
use crate::simulate::{simulate, Disturbance, PlanMargin, SimOptions, TimedEvent, STEP_S};
use crate::CtpError;
use ctp_solvers::Registry;
use serde::{Deserialize, Serialize};

/// What a simulation run is (the part of a [`Run`] beyond the case and
/// backend).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimCase {
    /// The disturbance.
    pub disturbance: Disturbance,
    /// Its seed.
    pub seed: u64,
    /// Periodic re-plans, s.
    pub replan_every_s: Option<f64>,
    /// Planning margins.
    pub margin: PlanMargin,
    /// Events.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<TimedEvent>,
}

/// What a simulation record adds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimSummary {
    /// The disturbance (compact form).
    pub disturbance: String,
    /// Its seed.
    pub seed: u64,
    /// Re-plans made (the first plan not counted).
    pub replans: usize,
    /// Solves that failed (their previous plan kept).
    pub failed: usize,
    /// The flown states meet every row.
    pub flown_holds: bool,
    /// Rows violated by the flown states.
    pub violations: Vec<String>,
    /// Arrival-time error, s ([`crate::simulate::SimReport::arrival_spread_s`]).
    pub arrival_spread_s: Option<f64>,
    /// Minimum separation flown, m.
    pub min_separation_m: Option<f64>,
    /// Miss distance of every release, m.
    pub miss_m: Vec<f64>,
    /// Latency of every re-plan, s (not deterministic).
    pub latency_s: Vec<f64>,
}

/// The `simulate` section of a suite spec, as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSim {
    scenarios: Vec<RawSimScenario>,
    seeds: Vec<u64>,
    disturbances: Vec<String>,
    replan_every_s: Option<f64>,
    #[serde(default)]
    margin_m: f64,
    #[serde(default)]
    speed_margin_mps: f64,
    events: Option<String>,
    collocation: Option<usize>,
    control_points: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSimScenario {
    path: String,
    name: Option<String>,
}

fn id_part(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// The runs of the `simulate` section: scenarios x disturbances x seeds x
/// backends, case ids `sim/{name}-d{k}-s{seed}` (`k` the disturbance's
/// position in the list, from 1).
pub(super) fn expand(
    file: &str,
    base: &std::path::Path,
    raw: RawSim,
    backends: &[String],
    settings_of: &dyn Fn(&str) -> RunSettings,
    runs: &mut Vec<Run>,
) -> Result<(), CtpError> {
    let err = |f: &str, m: String| spec_err(file, &format!("simulate.{f}"), m);
    if raw.seeds.is_empty() || raw.disturbances.is_empty() || raw.scenarios.is_empty() {
        return Err(err(
            "",
            "`scenarios`, `seeds` and `disturbances` must not be empty".into(),
        ));
    }
    let mut dist = Vec::new();
    for (i, d) in raw.disturbances.iter().enumerate() {
        dist.push(Disturbance::parse(d).map_err(|e| err(&format!("disturbances[{i}]"), e))?);
    }
    if let Some(e) = raw.replan_every_s.filter(|e| !(e.is_finite() && *e > 0.0)) {
        return Err(err(
            "replan_every_s",
            format!("{e}: must be a number of seconds > 0"),
        ));
    }
    let margin = PlanMargin {
        distance_m: raw.margin_m,
        speed_mps: raw.speed_margin_mps,
    };
    margin.validate().map_err(|e| err("margin_m", e))?;
    let events = match &raw.events {
        Some(p) => {
            let full = base.join(p);
            let text = std::fs::read_to_string(&full)
                .map_err(|e| err("events", format!("{}: {e}", full.display())))?;
            crate::simulate::parse_events(&text, p).map_err(|e| err("events", e.to_string()))?
        }
        None => Vec::new(),
    };
    for (i, s) in raw.scenarios.iter().enumerate() {
        let full = base.join(&s.path);
        let sc = ctp_model::scenario::Scenario::load(&full)
            .map_err(|e| err(&format!("scenarios[{i}].path"), e.to_string()))?;
        let full = std::fs::canonicalize(&full).unwrap_or(full);
        let name = s.name.clone().unwrap_or_else(|| sc.name.clone());
        if !id_part(&name) {
            return Err(err(
                &format!("scenarios[{i}].name"),
                format!("`{name}`: only letters, digits, `-`, `_` and `.` are allowed"),
            ));
        }
        let hash = scenario_hash(&sc)?;
        for (k, d) in dist.iter().enumerate() {
            for &seed in &raw.seeds {
                let case = format!("sim/{name}-d{}-s{seed}", k + 1);
                if runs.iter().any(|r| r.case == case) {
                    return Err(spec_err(
                        file,
                        "simulate",
                        format!("case `{case}` appears twice"),
                    ));
                }
                for b in backends {
                    runs.push(Run {
                        case: case.clone(),
                        backend: b.clone(),
                        source: Source::File {
                            path: full.display().to_string(),
                        },
                        collocation: raw.collocation,
                        control_points: raw.control_points,
                        settings: settings_of(b),
                        scenario_hash: hash.clone(),
                        simulate: Some(SimCase {
                            disturbance: d.clone(),
                            seed,
                            replan_every_s: raw.replan_every_s,
                            margin,
                            events: events.clone(),
                        }),
                    });
                }
            }
        }
    }
    Ok(())
}

/// Simulate one run in this process.
pub fn run_simulation(run: &Run, sim: &SimCase, registry: &Registry) -> Result<Record, CtpError> {
    let sc = run.scenario()?;
    let opts = SimOptions {
        replan_every_s: sim.replan_every_s,
        events: sim.events.clone(),
        disturbance: sim.disturbance.clone(),
        seed: sim.seed,
        step_s: STEP_S,
        margin: sim.margin,
        solve: run.options(registry),
    };
    let r = simulate(&sc, &opts, &mut |_| {})?;
    let mut rec = Record::failed(run, "", "");
    rec.scenario = sc.name.clone();
    rec.vehicles = sc.vehicles.len();
    rec.collocation = run
        .collocation
        .unwrap_or(sc.discretization.collocation_intervals);
    rec.control_points = run
        .control_points
        .unwrap_or(sc.discretization.control_points);
    let failed: Vec<_> = r.solves.iter().filter(|s| !s.verified).collect();
    rec.status = match failed.first() {
        None => "converged".into(),
        Some(s) if s.index == 0 => s.status.clone(),
        Some(_) => "replan_failed".into(),
    };
    rec.check_holds = Some(r.check.holds);
    rec.solved = r.success();
    rec.iterations = r.solves.iter().map(|s| s.iterations).sum();
    rec.stages = r.solves.len();
    rec.solve_time_s = r.solves.iter().map(|s| s.latency_s).sum();
    rec.times_s = vec![rec.solve_time_s];
    rec.objective = r.solves[0].objective;
    if !rec.solved {
        rec.message = failed
            .iter()
            .map(|s| format!("solve {} at t = {} s: {}", s.index, s.t_s, s.status))
            .chain(r.check.violations.iter().map(|v| {
                format!(
                    "flown {}: {:.3} {} at t = {:.2} s",
                    v.row, v.margin, v.unit, v.t_s
                )
            }))
            .collect::<Vec<_>>()
            .join("; ");
    }
    rec.simulation = Some(SimSummary {
        disturbance: r.disturbance.clone(),
        seed: r.seed,
        replans: r.replans().count(),
        failed: failed.len(),
        flown_holds: r.check.holds,
        violations: r.check.violations.iter().map(|v| v.row.clone()).collect(),
        arrival_spread_s: r.arrival_spread_s,
        min_separation_m: r.check.min_separation_m,
        miss_m: r.flights.iter().filter_map(|f| f.miss_m).collect(),
        latency_s: r.replans().map(|s| s.latency_s).collect(),
    });
    Ok(rec)
}

/// min, 5th percentile, median, 95th percentile, max of a sample (linear
/// interpolation between order statistics).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Distribution {
    /// Sample size.
    pub n: usize,
    /// Smallest.
    pub min: f64,
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

impl Distribution {
    /// Of the finite values of `v` (`None` when there are none).
    pub fn of(v: &[f64]) -> Option<Distribution> {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return None;
        }
        s.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let h = p * (s.len() - 1) as f64;
            let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
            s[lo] + (h - lo as f64) * (s[hi] - s[lo])
        };
        Some(Distribution {
            n: s.len(),
            min: s[0],
            p5: q(0.05),
            median: q(0.5),
            p95: q(0.95),
            max: s[s.len() - 1],
        })
    }
}

/// The simulations of one scenario, disturbance and backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimGroup {
    /// Scenario name.
    pub scenario: String,
    /// Disturbance (compact form).
    pub disturbance: String,
    /// Backend.
    pub backend: String,
    /// Simulations recorded.
    pub runs: usize,
    /// Every solve verified and the flight met the mission.
    pub succeeded: usize,
    /// Re-plans, and those that failed.
    pub replans: usize,
    /// Failed solves.
    pub failed_solves: usize,
    /// Simulations whose flight violated a row.
    pub violated: usize,
    /// Arrival-time error, s.
    pub arrival_spread_s: Option<Distribution>,
    /// Minimum separation flown, m.
    pub min_separation_m: Option<Distribution>,
    /// Miss distance at release (every release), m.
    pub miss_m: Option<Distribution>,
    /// Re-plan latency (every re-plan), ms.
    pub latency_ms: Option<Distribution>,
}

/// The Monte Carlo groups of the records (in first-seen order).
pub fn groups(records: &[&Record]) -> Vec<SimGroup> {
    let mut keys: Vec<(String, String, String)> = Vec::new();
    for r in records {
        if let Some(s) = &r.simulation {
            let k = (r.scenario.clone(), s.disturbance.clone(), r.backend.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
    }
    keys.into_iter()
        .map(|(scenario, disturbance, backend)| {
            let rs: Vec<(&Record, &SimSummary)> = records
                .iter()
                .filter_map(|r| r.simulation.as_ref().map(|s| (*r, s)))
                .filter(|(r, s)| {
                    r.scenario == scenario && s.disturbance == disturbance && r.backend == backend
                })
                .collect();
            let all = |f: &dyn Fn(&SimSummary) -> Vec<f64>| -> Vec<f64> {
                rs.iter().flat_map(|(_, s)| f(s)).collect()
            };
            SimGroup {
                runs: rs.len(),
                succeeded: rs.iter().filter(|(r, _)| r.solved).count(),
                replans: rs.iter().map(|(_, s)| s.replans).sum(),
                failed_solves: rs.iter().map(|(_, s)| s.failed).sum(),
                violated: rs.iter().filter(|(_, s)| !s.flown_holds).count(),
                arrival_spread_s: Distribution::of(&all(&|s| {
                    s.arrival_spread_s.into_iter().collect()
                })),
                min_separation_m: Distribution::of(&all(&|s| {
                    s.min_separation_m.into_iter().collect()
                })),
                miss_m: Distribution::of(&all(&|s| s.miss_m.clone())),
                latency_ms: Distribution::of(&all(&|s| {
                    s.latency_s.iter().map(|x| 1e3 * x).collect()
                })),
                scenario,
                disturbance,
                backend,
            }
        })
        .collect()
}

/// The markdown section of the groups (empty without simulations).
pub fn markdown(groups: &[SimGroup]) -> String {
    if groups.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## Closed-loop simulations (Monte Carlo)\n\nPer scenario, disturbance and backend: simulations that succeeded (every solve verified, the flight met every row), failed solves of the re-plans, flights that violated a row, and min / 5th percentile / median / 95th percentile / max of the arrival-time error, the minimum separation flown, the miss distance of every release and the latency of every re-plan (wall time, load-dependent).\n\n| scenario | disturbance | backend | succeeded | failed solves / re-plans | violated | arrival error (s) | min separation (m) | miss (m) | latency (ms) |\n|---|---|---|---:|---:|---:|---|---|---|---|\n",
    );
    let d = |x: &Option<Distribution>, digits: usize| {
        x.as_ref().map_or("-".to_string(), |d| {
            format!(
                "{:.p$} / {:.p$} / {:.p$} / {:.p$} / {:.p$}",
                d.min,
                d.p5,
                d.median,
                d.p95,
                d.max,
                p = digits
            )
        })
    };
    for g in groups {
        s += &format!(
            "| {} | `{}` | {} | {}/{} | {}/{} | {} | {} | {} | {} | {} |\n",
            g.scenario,
            g.disturbance,
            g.backend,
            g.succeeded,
            g.runs,
            g.failed_solves,
            g.replans,
            g.violated,
            d(&g.arrival_spread_s, 3),
            d(&g.min_separation_m, 1),
            d(&g.miss_m, 1),
            d(&g.latency_ms, 1)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate_between_order_statistics() {
        let d = Distribution::of(&[4.0, 1.0, 3.0, 2.0, 5.0, f64::NAN]).unwrap();
        assert_eq!((d.n, d.min, d.median, d.max), (5, 1.0, 3.0, 5.0));
        assert!((d.p5 - 1.2).abs() < 1e-12 && (d.p95 - 4.8).abs() < 1e-12);
        assert_eq!(Distribution::of(&[]), None);
    }
}
