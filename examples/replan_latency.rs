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
//! `--phases` (anywhere) adds, per warm re-plan, its stage lines and where
//! its CPU time went; `--time-limit=S` sets the wall-time limit of each
//! re-plan and cold solve (default 60 s; the plan has the pipeline's);
//! `--refine-tolerance=X` sets the refinement tolerance of every solve
//! (`SolveOptions::refine_tolerance`; by default the plan's and the cold
//! solve's is the backend's feasibility tolerance, a re-plan's the check's);
//! `--no-clear` starts each re-plan from the parent's remainder as it is,
//! not moved out of the threat (`ctp::replan_start`); `--starts=LIST`
//! (comma-separated, default `exact`) the warm starts to compare on the
//! same plan and threats: `exact`, the re-plan's own (the parent's
//! remainder on its exact knots, `ctp::replan::exact_start`), and
//! `uniform`, the remainder re-fitted onto the uniform knots
//! (`ctp::replan::remainder`), both with the multipliers the re-plan
//! carries.
//!
//! It prints one table: per case, backend and start, the re-plans
//! verified, the warm re-plan's median and 95th percentile (wall time, and
//! the process's CPU time, which a loaded machine inflates less), the cold
//! solve's medians (wall and CPU), the ratios of the medians (wall, CPU),
//! the warm re-plans' median iterations, and the CPU time and iterations of
//! a re-plan at the same time without any event.

use ctp::generate::{generate_with, Arrival, Generate, Layout};
use ctp::model::scenario::Scenario;
use ctp::model::verify::CheckOptions;
use ctp::pipeline::{solve, SolveOptions, SolveReport};
use ctp::replan::{derive, remainder, replan, Event, Replan};
use ctp::replan_start::{clear_of, PopUp};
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

/// CPU time of the process, s (all its threads: a re-plan checks the
/// parent's remainder on a second thread beside its solve; 0 where
/// `getrusage` fails).
fn cpu_s() -> f64 {
    // SAFETY: `getrusage` writes the `rusage` it is given and reads nothing
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    s(u.ru_utime) + s(u.ru_stime)
}

/// The warm start of a re-plan to measure.
#[derive(Clone, Copy, PartialEq)]
enum Start {
    /// The re-plan's own: the exact remainder's knots where it can.
    Exact,
    /// The remainder re-fitted onto the uniform knots.
    Uniform,
}

#[derive(Default)]
struct Row {
    ok: usize,
    tried: usize,
    warm: Vec<f64>,
    warm_cpu: Vec<f64>,
    cold: Vec<f64>,
    cold_cpu: Vec<f64>,
    iterations: Vec<f64>,
    /// CPU time (s) and iterations of the re-plan without events.
    quiet: (f64, usize),
}

/// Replace the warm start of `d` by the parent's remainder re-fitted onto
/// the uniform knots (`uniform`) and/or not moved out of the threat
/// (`!clear`); the re-plan's own start otherwise.
fn restart(d: &mut Replan, plan: &SolveReport, start: Start, clear: bool, threat: Option<&Event>) {
    if start == Start::Exact && clear {
        return;
    }
    for s in d.init.trajectories.iter_mut() {
        let t = plan
            .trajectories
            .iter()
            .find(|t| t.name == s.name)
            .expect("planned");
        let m = s.spline.control_points.len();
        *s = match start {
            Start::Uniform => remainder(t, AT / t.duration, AT, m),
            Start::Exact => {
                let tau0 = AT / t.duration;
                let rest = ctp::replan::exact_remainder(t, tau0, AT).expect("remainder");
                ctp::replan::exact_start(t, tau0, &rest, m)
                    .unwrap_or_else(|| remainder(t, tau0, AT, m))
            }
        };
        if let (true, Some(Event::Threat { center, radius, .. })) = (clear, threat) {
            let ob = PopUp {
                center: *center,
                radius: *radius,
                cylinder: false,
            };
            clear_of(s, &[ob]);
        }
    }
}

/// One warm re-plan of `d`: (wall s, CPU s, report).
fn warm(d: Replan, opts: &SolveOptions, phases: bool) -> Result<(f64, f64, SolveReport), String> {
    let (t0, c0) = (Instant::now(), cpu_s());
    let mut marks = Vec::new();
    let r = replan(d, opts, &mut |line| {
        if phases {
            eprintln!("    {line}");
        }
        marks.push((cpu_s() - c0, line.to_string()))
    })
    .map_err(|e| e.to_string())?;
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
    if phases {
        print_phases(&marks, &r.report, cpu);
        let c1 = cpu_s();
        let mut copt = CheckOptions::for_mission(&r.report.mission);
        copt.collocation_intervals = r
            .report
            .stages
            .last()
            .map_or(1, |s| s.collocation_intervals);
        let _ = ctp::model::verify::check(&r.report.mission, &r.report.trajectories, &copt);
        eprintln!("  (one check alone: {:.0} ms CPU)", 1e3 * (cpu_s() - c1));
    }
    Ok((wall, cpu, r.report))
}

/// The threats of the module docs: (aircraft, along, event).
fn threats(plan: &SolveReport) -> Vec<(String, f64, Event)> {
    let mut out = Vec::new();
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
            if starts_clear {
                let ev = Event::Threat {
                    name: "POP".into(),
                    center,
                    radius,
                };
                out.push((t.name.clone(), along, ev));
            }
        }
    }
    out
}

fn measure(
    sc: &Scenario,
    opts: &SolveOptions,
    phases: bool,
    clear_start: bool,
    starts: &[Start],
) -> Result<Vec<Row>, String> {
    // the plan under the default time limit (a loaded machine can take
    // minutes over a fleet), the re-plans and cold solves under `opts`'
    let plan_opts = SolveOptions {
        time_limit_s: SolveOptions::default().time_limit_s,
        ..opts.clone()
    };
    let plan = solve(sc, &plan_opts).map_err(|e| e.to_string())?;
    if !plan.success() {
        return Err(format!("plan not solved: {}", plan.verdict()));
    }
    let mut rows: Vec<Row> = starts.iter().map(|_| Row::default()).collect();
    let derive_at = |events: &[Event]| {
        derive(
            sc,
            &plan.trajectories,
            Some(&plan.multipliers),
            "",
            AT,
            events,
        )
        .map_err(|e| e.to_string())
    };
    for (row, &start) in rows.iter_mut().zip(starts) {
        let mut d = derive_at(&[])?;
        restart(&mut d, &plan, start, true, None);
        let (_, cpu, r) = warm(d, opts, phases)?;
        eprintln!(
            "{} {} no event: {}, {} it, {} stage(s), {:.0} ms CPU",
            sc.name,
            opts.solver,
            r.verdict(),
            r.iterations(),
            r.stages.len(),
            1e3 * cpu
        );
        row.quiet = (cpu, r.iterations());
    }
    for (name, along, ev) in threats(&plan) {
        let mut derived = None;
        for (row, &start) in rows.iter_mut().zip(starts) {
            let mut d = derive_at(std::slice::from_ref(&ev))?;
            restart(&mut d, &plan, start, clear_start, Some(&ev));
            derived = Some(d.scenario.clone());
            row.tried += 1;
            let (wall, cpu, r) = warm(d, opts, phases)?;
            row.warm.push(wall);
            row.warm_cpu.push(cpu);
            row.iterations.push(r.iterations() as f64);
            row.ok += usize::from(r.success());
            eprintln!(
                "{} {} threat on {name} at {along}: {} in {wall:.3} s ({:.0} ms CPU), {} it, {} stage(s)",
                sc.name,
                opts.solver,
                r.verdict(),
                1e3 * cpu,
                r.iterations(),
                r.stages.len()
            );
        }
        let derived = derived.expect("at least one start");
        let (t0, c0) = (Instant::now(), cpu_s());
        let _ = solve(&derived, opts);
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
        for row in rows.iter_mut() {
            row.cold.push(wall);
            row.cold_cpu.push(cpu);
        }
    }
    Ok(rows)
}

/// With `--phases`: where one warm re-plan's CPU time went, from the
/// pipeline's progress lines (`marks`: the process's CPU time since the
/// start, line): the set-up of the first stage (the derived problem, the
/// NLP built, the carried and predicted refinement points), then per stage
/// the CPU time to the next stage's line (its solve, then the refinement
/// scan and the next NLP built; after the last one, the last scan and the
/// final check) beside the backend's iterations, wall time and counters
/// (`Outcome::counters`: QP solves, elastic QPs, ...). The check
/// of the parent's remainder runs on its own thread beside the set-up and
/// the first solve, and its CPU time is counted with them.
fn print_phases(marks: &[(f64, String)], r: &SolveReport, total: f64) {
    let mut parts = Vec::new();
    let mut last = 0.0;
    let mut stages = r.stages.iter();
    let mut open: Option<String> = None;
    for (t, line) in marks {
        if line.starts_with("the parent's remainder") {
            // after the solve and its final check
            if let Some(st) = open.take() {
                parts.push(format!("{st} + final check {:.0}", 1e3 * (t - last)));
            }
        } else if line.contains("variables") {
            match open.take() {
                Some(st) => parts.push(format!("{st} {:.0}", 1e3 * (t - last))),
                None => parts.push(format!("set-up {:.0}", 1e3 * (t - last))),
            }
            let Some(st) = stages.next() else { break };
            let counters: Vec<String> = st
                .counters
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect();
            open = Some(format!(
                "{} [{} it, {:.0} wall; {}]",
                st.kind,
                st.iterations,
                1e3 * st.solve_time_s,
                counters.join(", ")
            ));
        } else {
            continue;
        }
        last = *t;
    }
    if let Some(st) = open {
        parts.push(format!("{st} + final check {:.0}", 1e3 * (total - last)));
    }
    eprintln!("  ms CPU: {}", parts.join(", "));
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
    let phases = std::env::args().any(|a| a == "--phases");
    let clear = !std::env::args().any(|a| a == "--no-clear");
    let refine_tolerance = std::env::args().find_map(|a| {
        a.strip_prefix("--refine-tolerance=")
            .map(|x| x.parse::<f64>().expect("--refine-tolerance=NUMBER"))
    });
    let time_limit_s = std::env::args()
        .find_map(|a| {
            a.strip_prefix("--time-limit=")
                .map(|x| x.parse::<f64>().expect("--time-limit=SECONDS"))
        })
        .unwrap_or(60.0);
    let start_names: Vec<(String, Start)> = std::env::args()
        .find_map(|a| a.strip_prefix("--starts=").map(String::from))
        .unwrap_or_else(|| "exact".into())
        .split(',')
        .map(|n| match n {
            "exact" => (n.to_string(), Start::Exact),
            "uniform" => (n.to_string(), Start::Uniform),
            _ => panic!("--starts: exact or uniform, not {n:?}"),
        })
        .collect();
    let starts: Vec<Start> = start_names.iter().map(|(_, s)| *s).collect();
    let mut args = std::env::args().skip(1).filter(|a| !a.starts_with("--"));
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
    println!("| case | backend | start | re-plans verified | warm median (s) | warm p95 (s) | warm CPU median (s) | warm CPU p95 (s) | cold median (s) | cold CPU median (s) | cold / warm | cold / warm, CPU | warm iterations (median) | no event: CPU (s) | no event: iterations |");
    println!("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for name in &cases {
        let sc = case(name);
        let fleet = name.ends_with('8');
        for solver in solvers.iter().take(if fleet { 1 } else { usize::MAX }) {
            let opts = SolveOptions {
                solver: solver.clone(),
                time_limit_s,
                refine_tolerance,
                ..SolveOptions::default()
            };
            let rows = match measure(&sc, &opts, phases, clear, &starts) {
                Ok(r) => r,
                Err(e) => {
                    println!("| {name} | {solver} | | {e} | | | | | | | | | | | |");
                    continue;
                }
            };
            for (mut r, (start, _)) in rows.into_iter().zip(&start_names) {
                if r.warm.is_empty() {
                    println!(
                        "| {name} | {solver} | {start} | 0 | | | | | | | | | | {:.3} | {} |",
                        r.quiet.0, r.quiet.1
                    );
                    continue;
                }
                let wm = quantile(&mut r.warm, 0.5);
                let wp = quantile(&mut r.warm, 0.95);
                let cm = quantile(&mut r.warm_cpu, 0.5);
                let cp = quantile(&mut r.warm_cpu, 0.95);
                let cold = quantile(&mut r.cold, 0.5);
                let cold_cpu = quantile(&mut r.cold_cpu, 0.5);
                let it = quantile(&mut r.iterations, 0.5);
                println!(
                    "| {name} | {solver} | {start} | {}/{} | {wm:.3} | {wp:.3} | {cm:.3} | {cp:.3} | {cold:.3} | {cold_cpu:.3} | {:.1}x | {:.1}x | {it} | {:.3} | {} |",
                    r.ok,
                    r.tried,
                    cold / wm,
                    cold_cpu / cm,
                    r.quiet.0,
                    r.quiet.1
                );
            }
        }
    }
}
