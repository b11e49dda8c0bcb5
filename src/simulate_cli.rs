//! `ctp simulate`: the closed loop of [`ctp::simulate`] from the command
//! line, its record and its figures.

use ctp::pipeline::SolveOptions;
use ctp::simulate::{parse_events, simulate, Disturbance, ReplanLog, SimOptions, SimReport};
use ctp::CtpError;
use ctp_model::scenario::Scenario;
use std::path::Path;

/// The options of `ctp simulate`.
#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Scenario JSON file.
    scenario: String,
    /// Events: a JSON array of event objects, each with `at` (s) beside
    /// the keys of a `ctp replan` event (threat, no_fly_zone, target_moved,
    /// aircraft_lost, timing); each triggers a re-plan at its time.
    #[arg(long, value_name = "EVENTS.json")]
    events: Option<String>,
    /// Re-plan from the measured states every this many seconds (while
    /// the next release is more than half a period away; after a release
    /// the others are re-planned, held against it).
    #[arg(long = "replan-every", value_name = "SECONDS")]
    replan_every: Option<f64>,
    /// Disturbance: `none`, the compact form
    /// `wind:speed=5,heading=90;gust:sigma=3,L=300;noise:nx=0.01,nh=0.02,mu=0.5,tau=1`
    /// (any of the three parts), inline JSON, or a JSON file
    /// (docs/replanning.md).
    #[arg(long, default_value = "none")]
    disturbance: String,
    /// Seed of the gusts and the control noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// RK4 integration step, s.
    #[arg(long, default_value_t = ctp::simulate::STEP_S)]
    step: f64,
    /// Planning margin, m: the plans are made for the mission with every
    /// obstacle radius and the safety radius grown and the area and the
    /// altitude limits shrunk by this; the flight is judged against the
    /// mission itself.
    #[arg(long, default_value_t = 0.0)]
    margin: f64,
    /// Planning margin on the speed limits, m/s.
    #[arg(long = "speed-margin", default_value_t = 0.0)]
    speed_margin: f64,
    /// Backend of the plan and the re-plans.
    #[arg(long, default_value = "sqp")]
    solver: String,
    /// Time limit of each solve, s.
    #[arg(long = "time-limit", default_value_t = 60.0)]
    time_limit: f64,
    /// Backend option KEY=VALUE, repeatable.
    #[arg(long = "option", value_name = "KEY=VALUE")]
    option: Vec<String>,
    /// Output directory: simulation.json and the figures (top_view.svg,
    /// separation.svg, latency.svg).
    #[arg(long)]
    out: String,
    /// No line per solve.
    #[arg(long)]
    quiet: bool,
}

fn io(path: &str, source: std::io::Error) -> CtpError {
    CtpError::Io {
        path: path.to_string(),
        source,
    }
}

fn disturbance(spec: &str) -> Result<Disturbance, CtpError> {
    let usage = |m: String| CtpError::Usage(format!("--disturbance {spec}: {m}"));
    let text = if !spec.trim_start().starts_with('{') && Path::new(spec).is_file() {
        std::fs::read_to_string(spec).map_err(|e| io(spec, e))?
    } else {
        spec.to_string()
    };
    Disturbance::parse(&text).map_err(usage)
}

fn options(args: &SimulateArgs) -> Result<SimOptions, CtpError> {
    let events = match &args.events {
        Some(p) => parse_events(&std::fs::read_to_string(p).map_err(|e| io(p, e))?, p)?,
        None => Vec::new(),
    };
    let mut solve = SolveOptions {
        solver: args.solver.clone(),
        time_limit_s: args.time_limit,
        registry: ctp::registry(),
        ..SolveOptions::default()
    };
    solve.settings = solve.settings.with_time_limit(args.time_limit);
    for o in &args.option {
        let (k, v) = o
            .split_once('=')
            .filter(|(k, _)| !k.trim().is_empty())
            .ok_or_else(|| CtpError::Usage(format!("--option expects KEY=VALUE, got `{o}`")))?;
        solve.settings = solve
            .settings
            .with_option(k.trim().to_string(), v.trim().to_string());
    }
    Ok(SimOptions {
        replan_every_s: args.replan_every,
        events,
        disturbance: disturbance(&args.disturbance)?,
        seed: args.seed,
        step_s: args.step,
        margin: ctp::simulate::PlanMargin {
            distance_m: args.margin,
            speed_mps: args.speed_margin,
        },
        solve,
    })
}

fn line(l: &ReplanLog) -> String {
    let what = if l.index == 0 {
        "plan".to_string()
    } else {
        format!("re-plan {} ({})", l.index, l.trigger)
    };
    format!(
        "t = {:7.2} s  {what}: {}, {} iterations, {:.1} ms{}",
        l.t_s,
        if l.verified {
            "verified".to_string()
        } else {
            format!("FAILED [{}]", l.status)
        },
        l.iterations,
        1e3 * l.latency_s,
        if l.kept_previous {
            format!(" — {}", l.message)
        } else {
            String::new()
        }
    )
}

fn summary(r: &SimReport) -> String {
    let lat: Vec<f64> = r.replans().map(|l| 1e3 * l.latency_s).collect();
    let failed = r.solves.iter().filter(|l| !l.verified).count();
    let mut s = format!(
        "{}: {} re-plan(s), {} failed; disturbance {}, seed {}, planning margin {} m, {} m/s\n",
        r.scenario,
        lat.len(),
        failed,
        r.disturbance,
        r.seed,
        r.margin.distance_m,
        r.margin.speed_mps
    );
    if !lat.is_empty() {
        s += &format!(
            "re-plan latency                  median {:.1} ms, max {:.1} ms\n",
            ctp::quality::median(&lat),
            lat.iter().copied().fold(0.0, f64::max)
        );
    }
    if let Some(m) = r.check.min_separation_m {
        s += &format!("minimum separation flown         {m:.1} m\n");
    }
    if let Some(a) = r.arrival_spread_s {
        s += &format!("arrival-time error               {a:.3} s\n");
    }
    for f in &r.flights {
        match (f.release_s, f.lost_s) {
            (Some(t), _) => {
                let miss = f.miss_m.map_or("-".into(), |m| format!("{m:.1} m"));
                s += &format!("{:<32} released at {t:.2} s, miss {miss}\n", f.name);
            }
            (None, Some(t)) => s += &format!("{:<32} lost at {t:.2} s\n", f.name),
            _ => {}
        }
    }
    if r.check.holds {
        s += "flown trajectories meet every path and separation row\n";
    } else {
        s += &format!(
            "flown trajectories VIOLATE {} row(s), worst:\n",
            r.check.violations.len()
        );
        for v in r.check.violations.iter().take(5) {
            s += &format!(
                "  {}: {:.3} {} at t = {:.2} s\n",
                v.row, v.margin, v.unit, v.t_s
            );
        }
    }
    s
}

/// Run `ctp simulate`; `Ok(false)` when a solve failed or the flown
/// trajectories violate the mission (the record and figures are written
/// either way).
pub fn run(args: SimulateArgs) -> Result<(bool, String), CtpError> {
    let sc = Scenario::load(&args.scenario)?;
    let opts = options(&args)?;
    let quiet = args.quiet;
    let report = simulate(&sc, &opts, &mut |l| {
        if !quiet {
            eprintln!("{}", line(l));
        }
    })?;
    std::fs::create_dir_all(&args.out).map_err(|e| io(&args.out, e))?;
    let path = Path::new(&args.out).join("simulation.json");
    let text = serde_json::to_string_pretty(&report).expect("reports serialize") + "\n";
    std::fs::write(&path, text).map_err(|e| io(&path.display().to_string(), e))?;
    let mission = ctp_model::Mission::from_scenario(&sc);
    let figs = ctp::plot::simulation::write(&report, &mission, &opts.events, Path::new(&args.out))?;
    let mut s = summary(&report);
    s += &format!("written: {}", path.display());
    for f in figs {
        s += &format!(", {}", f.display());
    }
    Ok((report.success(), s))
}
