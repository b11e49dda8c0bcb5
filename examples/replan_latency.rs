//! Re-plan latency on the bundled scenarios: a pop-up threat over the first
//! aircraft's remaining path at several times into the plan; each re-plan
//! warm-started from the plan's remainder, and the same derived problem
//! solved cold (the straight-line guess and the coarse grids) beside it.
//!
//!     cargo run --release --features ipopt --example replan_latency [-- SOLVERS]
//!
//! SOLVERS is a comma-separated list (default: every backend compiled in).
//! It prints one table: per scenario and backend, the re-plans verified,
//! the median and 95th percentile of the warm re-plan's solve time, the
//! median of the cold solve's, and their ratio.

use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions};
use ctp::replan::{derive, replan, Event};
use std::time::Instant;

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn main() {
    let solvers: Vec<String> = std::env::args()
        .nth(1)
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_else(|| {
            ctp::registry()
                .names()
                .iter()
                .map(|s| s.to_string())
                .collect()
        });
    println!("| scenario | backend | re-plans verified | warm median (s) | warm p95 (s) | cold median (s) | cold / warm |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    for n in [1, 2] {
        let path = format!("{}/scenarios/scenario{n}.json", env!("CARGO_MANIFEST_DIR"));
        let sc = Scenario::load(&path).expect("bundled scenario");
        for solver in &solvers {
            let opts = SolveOptions {
                solver: solver.clone(),
                time_limit_s: 30.0,
                ..SolveOptions::default()
            };
            let plan = solve(&sc, &opts).expect("plan");
            if !plan.success() {
                println!(
                    "| scenario{n} | {solver} | plan not solved: {} | | | | |",
                    plan.verdict()
                );
                continue;
            }
            let t0 = &plan.trajectories[0];
            let first_release = plan
                .trajectories
                .iter()
                .map(|t| t.duration)
                .fold(f64::INFINITY, f64::min);
            let (mut warm, mut cold, mut ok, mut tried) = (Vec::new(), Vec::new(), 0, 0);
            for k in 1..=8 {
                let at = first_release * k as f64 / 12.0;
                // the threat: halfway along the first aircraft's remainder,
                // reaching 300 m above it; skipped where it would cover an
                // aircraft's start or an AAR centre
                let tau = (at / t0.duration + 1.0) / 2.0;
                let p = t0.spline.eval(tau).p;
                let (center, radius) = ([p[0], p[1], 0.0], p[2] + 300.0);
                let clear = |q: [f64; 3], gap: f64| {
                    let d = (0..3)
                        .map(|c| (q[c] - center[c]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    d > radius + gap
                };
                let starts_clear = plan.trajectories.iter().all(|t| {
                    clear(t.spline.eval(at / t.duration).p, 1000.0)
                        && clear(t.spline.eval(1.0).p, 2000.0)
                });
                if !starts_clear {
                    continue;
                }
                let ev = Event::Threat {
                    name: "POP".into(),
                    center,
                    radius,
                };
                let Ok(d) = derive(
                    &sc,
                    &plan.trajectories,
                    Some(&plan.multipliers),
                    "",
                    at,
                    &[ev],
                ) else {
                    continue;
                };
                tried += 1;
                let derived = d.scenario.clone();
                let t = Instant::now();
                let r = replan(d, &opts, &mut |_| {}).expect("re-plan");
                warm.push(t.elapsed().as_secs_f64());
                ok += usize::from(r.report.success());
                eprintln!(
                    "scenario{n} {solver} at {at:.1} s: {} in {:.3} s",
                    r.report.verdict(),
                    warm.last().unwrap()
                );
                let t = Instant::now();
                let _ = solve(&derived, &opts);
                cold.push(t.elapsed().as_secs_f64());
            }
            if warm.is_empty() {
                println!("| scenario{n} | {solver} | 0 | | | | |");
                continue;
            }
            let wm = quantile(&mut warm, 0.5);
            let wp = quantile(&mut warm, 0.95);
            let cm = quantile(&mut cold, 0.5);
            println!(
                "| scenario{n} | {solver} | {ok}/{tried} | {wm:.3} | {wp:.3} | {cm:.3} | {:.1}x |",
                cm / wm
            );
        }
    }
}
