//! Re-plan latency (issue targets of docs/replanning.md): a pop-up threat
//! 30 s into the plan, in the path of one aircraft, on the bundled
//! scenarios and on generated fleets of 8 (lanes and crossing). Each
//! re-plan is warm-started from the plan's remainder ([`replan`]), and the
//! same derived problem is solved cold (the straight-line guess and the
//! coarse grids) beside it.
//!
//!     cargo run --release --features ipopt --example replan_latency [-- SOLVERS [CASES]]
//!
//! SOLVERS is a comma-separated list (default: every backend compiled in);
//! CASES a comma-separated subset of `scenario1,scenario2,lanes8,crossing8`
//! (default: all; the fleets with the first solver only). The threats: for
//! each aircraft in turn (on a fleet, every fourth), a hemisphere centred under its remaining path at
//! 30 %, 45 % and 60 % of the remainder, reaching 300 m above it, skipped
//! where it would cover an aircraft's position at 30 s or an AAR centre.
//!
//! It prints one table: per case and backend, the re-plans verified, the
//! warm re-plan's median and 95th percentile (wall time, and the thread's
//! CPU time, which a loaded machine inflates less), the cold solve's
//! median, their ratio, and the warm re-plans' median iterations.

use ctp::generate::{generate_with, Arrival, Generate, Layout};
use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions};
use ctp::replan::{derive, replan, Event};
use std::time::Instant;

/// The re-plan time into the plan, s.
const AT: f64 = 30.0;

/// Where along an aircraft's remainder the threat is centred.
const ALONG: [f64; 3] = [0.3, 0.45, 0.6];

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

/// CPU time of the calling thread, s (Linux's scheduler statistics,
/// exact to a scheduler tick; 0 elsewhere).
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |ns| ns * 1e-9)
}

struct Row {
    ok: usize,
    tried: usize,
    warm: Vec<f64>,
    warm_cpu: Vec<f64>,
    cold: Vec<f64>,
    iterations: Vec<f64>,
}

fn measure(sc: &Scenario, opts: &SolveOptions) -> Result<Row, String> {
    let plan = solve(sc, opts).map_err(|e| e.to_string())?;
    if !plan.success() {
        return Err(format!("plan not solved: {}", plan.verdict()));
    }
    let mut row = Row {
        ok: 0,
        tried: 0,
        warm: Vec::new(),
        warm_cpu: Vec::new(),
        cold: Vec::new(),
        iterations: Vec::new(),
    };
    // on a fleet, the threats of every fourth aircraft
    let step = if plan.trajectories.len() > 4 { 4 } else { 1 };
    for t in plan.trajectories.iter().step_by(step) {
        for along in ALONG {
            let tau = AT / t.duration + along * (1.0 - AT / t.duration);
            let p = t.spline.eval(tau).p;
            let (center, radius) = ([p[0], p[1], 0.0], p[2] + 300.0);
            let clear = |q: [f64; 3], gap: f64| {
                let d = (0..3)
                    .map(|c| (q[c] - center[c]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                d > radius + gap
            };
            let starts_clear = plan.trajectories.iter().all(|t| {
                clear(t.spline.eval(AT / t.duration).p, 1000.0)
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
            let d = derive(
                sc,
                &plan.trajectories,
                Some(&plan.multipliers),
                "",
                AT,
                &[ev],
            )
            .map_err(|e| e.to_string())?;
            row.tried += 1;
            let derived = d.scenario.clone();
            let (t0, c0) = (Instant::now(), thread_cpu_s());
            let r = replan(d, opts, &mut |_| {}).map_err(|e| e.to_string())?;
            row.warm.push(t0.elapsed().as_secs_f64());
            row.warm_cpu.push(thread_cpu_s() - c0);
            row.iterations.push(r.report.iterations() as f64);
            row.ok += usize::from(r.report.success());
            eprintln!(
                "{} {} threat on {} at {along}: {} in {:.3} s, {} it, {} stage(s)",
                sc.name,
                opts.solver,
                t.name,
                r.report.verdict(),
                row.warm.last().unwrap(),
                r.report.iterations(),
                r.report.stages.len()
            );
            let t0 = Instant::now();
            let _ = solve(&derived, opts);
            row.cold.push(t0.elapsed().as_secs_f64());
        }
    }
    Ok(row)
}

fn case(name: &str) -> Scenario {
    let fleet = |layout| {
        generate_with(&Generate {
            vehicles: 8,
            seed: 1,
            layout,
            arrival: Arrival::Simultaneous,
        })
        .expect("generated fleet")
    };
    match name {
        "lanes8" => fleet(Layout::Lanes),
        "crossing8" => fleet(Layout::Crossing),
        _ => Scenario::load(format!(
            "{}/scenarios/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("bundled scenario"),
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let solvers: Vec<String> = args
        .next()
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_else(|| {
            ctp::registry()
                .names()
                .iter()
                .map(|s| s.to_string())
                .collect()
        });
    let cases: Vec<String> = args
        .next()
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_else(|| {
            ["scenario1", "scenario2", "lanes8", "crossing8"]
                .map(String::from)
                .to_vec()
        });
    println!("| case | backend | re-plans verified | warm median (s) | warm p95 (s) | warm CPU median (s) | warm CPU p95 (s) | cold median (s) | cold / warm | warm iterations (median) |");
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for name in &cases {
        let sc = case(name);
        let fleet = name.ends_with('8');
        for solver in solvers.iter().take(if fleet { 1 } else { usize::MAX }) {
            let opts = SolveOptions {
                solver: solver.clone(),
                time_limit_s: 60.0,
                ..SolveOptions::default()
            };
            let mut r = match measure(&sc, &opts) {
                Ok(r) if !r.warm.is_empty() => r,
                Ok(_) => {
                    println!("| {name} | {solver} | 0 | | | | | | | |");
                    continue;
                }
                Err(e) => {
                    println!("| {name} | {solver} | {e} | | | | | | | |");
                    continue;
                }
            };
            let wm = quantile(&mut r.warm, 0.5);
            let wp = quantile(&mut r.warm, 0.95);
            let cm = quantile(&mut r.warm_cpu, 0.5);
            let cp = quantile(&mut r.warm_cpu, 0.95);
            let cold = quantile(&mut r.cold, 0.5);
            let it = quantile(&mut r.iterations, 0.5);
            println!(
                "| {name} | {solver} | {}/{} | {wm:.3} | {wp:.3} | {cm:.2} | {cp:.2} | {cold:.3} | {:.1}x | {it} |",
                r.ok,
                r.tried,
                cold / wm
            );
        }
    }
}
