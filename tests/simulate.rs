//! Closed-loop simulation: the flatness map verified by integration, the
//! re-plans from measured states, determinism per seed, and the bad
//! inputs of `ctp simulate`.

use ctp::model::bspline::Spline;
use ctp::model::scenario::Scenario;
use ctp::replan::Event;
use ctp::simulate::{simulate, Disturbance, SimOptions, SimReport, TimedEvent};

mod common;
use common::{ctp, text, tmp};

fn scenario1() -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/scenario1.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn run(opts: &SimOptions) -> SimReport {
    simulate(&scenario1(), opts, &mut |_| {}).unwrap()
}

/// The largest distance of the flown positions from the first plan's.
fn deviation_from_first_plan(r: &SimReport) -> f64 {
    let mut dev: f64 = 0.0;
    for (f, v) in r.flights.iter().zip(&r.plans[0].vehicles) {
        assert_eq!(f.name, v.name);
        let sp = Spline::with_knots(v.knots.clone(), v.control_points.clone()).unwrap();
        for (t, p) in f.t.iter().zip(&f.position) {
            let q = sp.eval((t / v.duration_s).min(1.0)).p;
            let d = (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>().sqrt();
            dev = dev.max(d);
        }
    }
    dev
}

/// MODEL.md: integrating eqs (14)-(15) in true time from the recovered
/// state with the recovered controls reproduces the B-spline. Without
/// disturbance and without re-plans the flight (RK4, 0.02 s) stays within
/// 0.1 m of the plan, meets every row, and both aircraft release at the
/// planned (common) time.
/// The planning margin of the simulations: 30 m on every distance.
const MARGIN: ctp::simulate::PlanMargin = ctp::simulate::PlanMargin {
    distance_m: 30.0,
    speed_mps: 0.0,
};

/// A coarse grid keeps the simulations cheap.
fn coarse() -> ctp::pipeline::SolveOptions {
    ctp::pipeline::SolveOptions {
        collocation: Some(25),
        control_points: Some(10),
        ..Default::default()
    }
}

#[test]
fn without_disturbance_the_flight_is_the_plan() {
    let r = run(&SimOptions::default());
    assert!(r.solves[0].verified, "{}", r.solves[0].message);
    let dev = deviation_from_first_plan(&r);
    assert!(dev < 0.1, "flown {dev} m from the plan");
    assert!(r.check.holds, "{:?}", r.check.violations);
    assert!(r.arrival_spread_s.unwrap() < 1e-9);
    for (f, v) in r.flights.iter().zip(&r.plans[0].vehicles) {
        assert_eq!(f.release_s, Some(v.duration_s));
        assert!(f.miss_m.is_some());
    }
    assert!(r.success());
}

/// Gusts and control noise: re-plans from the measured states, each
/// verified; the flight is the same bit for bit for the same seed (apart
/// from the measured latencies) and differs for another seed.
#[test]
fn disturbed_flights_replan_and_are_deterministic_per_seed() {
    let d = Disturbance::parse("wind:speed=1,heading=30;gust:sigma=1,L=300").unwrap();
    let opts = SimOptions {
        replan_every_s: Some(40.0),
        disturbance: d,
        seed: 11,
        margin: MARGIN,
        events: vec![TimedEvent {
            at_s: 45.0,
            event: Event::NoFlyZone {
                name: "POP".into(),
                center: [26000.0, 10000.0],
                radius: 1000.0,
            },
        }],
        solve: coarse(),
        ..SimOptions::default()
    };
    let a = run(&opts);
    let replans: Vec<_> = a.replans().collect();
    // every 40 s while the release is more than 20 s away, and the event
    assert_eq!(
        replans.iter().map(|l| l.t_s).collect::<Vec<_>>(),
        [40.0, 45.0, 80.0]
    );
    assert!(replans.iter().any(|l| l.trigger == "event"));
    for l in &replans {
        assert!(
            l.verified,
            "re-plan {} at {} s: {}",
            l.index, l.t_s, l.message
        );
        assert!(l.drift_m.unwrap() > 0.0);
    }
    assert_eq!(a.plans.len(), 1 + replans.len());
    assert!(
        deviation_from_first_plan(&a) > 1.0,
        "the disturbance moved nothing"
    );
    let b = run(&opts);
    assert_eq!(
        serde_json::to_string(&a.without_times()).unwrap(),
        serde_json::to_string(&b.without_times()).unwrap()
    );
    let c = run(&SimOptions { seed: 12, ..opts });
    assert_ne!(a.flights, c.flights);
}

/// Control noise on n_x carries an aircraft that cruises on v_max past it
/// between re-plans (scenario 1, seed 3: 300.6 m/s at 40 s); the re-plan
/// starts on the limit, its rate turned inward, says so, and is verified.
#[test]
fn a_measured_state_beyond_a_limit_starts_the_replan_on_it() {
    let opts = SimOptions {
        replan_every_s: Some(40.0),
        disturbance: Disturbance::parse("noise:nx=0.01,nh=0.02,mu=0.5").unwrap(),
        seed: 3,
        margin: MARGIN,
        solve: coarse(),
        ..SimOptions::default()
    };
    let a = run(&opts);
    let replans: Vec<_> = a.replans().collect();
    assert_eq!(replans.len(), 2);
    for l in &replans {
        assert!(l.verified, "re-plan at {} s: {}", l.t_s, l.message);
    }
    let on = replans
        .iter()
        .find(|l| l.message.contains("airspeed"))
        .expect("a start put on v_max");
    assert!(
        on.message.contains("put on the limit 300 m/s"),
        "{}",
        on.message
    );
}

fn fails_with(args: &[&str], needle: &str) {
    let o = ctp(args);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(needle), "expected `{needle}` in: {}", text(&o));
}

#[test]
fn bad_simulation_inputs_exit_2_naming_the_cause() {
    let out = tmp("bad");
    let o = out.to_str().unwrap();
    let s1 = "scenarios/scenario1.json";
    fails_with(
        &[
            "simulate",
            s1,
            "--disturbance",
            "gust:sigma=3,Q=300",
            "--out",
            o,
        ],
        "unknown key `Q`",
    );
    fails_with(
        &[
            "simulate",
            s1,
            "--disturbance",
            "gust:sigma=-3,L=300",
            "--out",
            o,
        ],
        "gust sigma = -3",
    );
    fails_with(
        &["simulate", s1, "--disturbance", "hail:x=1", "--out", o],
        "unknown disturbance `hail`",
    );
    fails_with(
        &["simulate", s1, "--replan-every", "0", "--out", o],
        "--replan-every 0",
    );
    let ev = out.join("late.json");
    std::fs::write(
        &ev,
        r#"[{"at": 100000, "kind": "no_fly_zone", "name": "Z", "center": [1, 1], "radius": 10}]"#,
    )
    .unwrap();
    fails_with(
        &["simulate", s1, "--events", ev.to_str().unwrap(), "--out", o],
        "beyond the mission",
    );
    std::fs::write(&ev, r#"[{"kind": "aircraft_lost", "vehicle": "UCAV1"}]"#).unwrap();
    fails_with(
        &["simulate", s1, "--events", ev.to_str().unwrap(), "--out", o],
        "`at` (s) is missing",
    );
}

#[test]
fn the_command_writes_the_flights_and_the_figures() {
    let out = tmp("cli");
    let o = ctp(&[
        "simulate",
        "scenarios/scenario1.json",
        "--replan-every",
        "40",
        "--disturbance",
        "gust:sigma=1,L=300",
        "--seed",
        "3",
        "--margin",
        "30",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("2 re-plan(s), 0 failed"), "{stdout}");
    assert!(stdout.contains("flown trajectories meet every path and separation row"));
    let r: SimReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("simulation.json")).unwrap())
            .unwrap();
    assert_eq!(r.disturbance, "gust:sigma=1,L=300");
    assert_eq!(r.solves.len(), 3);
    for f in ["top_view.svg", "separation.svg", "latency.svg"] {
        let svg = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(svg.starts_with("<svg"), "{f}");
    }
}

/// A Monte Carlo suite: scenario 1 on a coarse grid, 2 seeds, through
/// `ctp suite` (a child process per simulation): the records carry the
/// simulations' figures, the report their distributions.
#[test]
fn a_monte_carlo_suite_reports_the_distributions() {
    let dir = tmp("mc");
    let spec = dir.join("mc.json");
    let s1 = format!("{}/scenarios/scenario1.json", env!("CARGO_MANIFEST_DIR"));
    let body = serde_json::json!({
        "name": "mc",
        "backends": ["sqp"],
        "settings": {"time_limit_s": 60},
        "simulate": {
            "scenarios": [{"path": s1, "name": "s1"}],
            "seeds": [1, 2],
            "disturbances": ["gust:sigma=1,L=300"],
            "replan_every_s": 40,
            "margin_m": 30,
            "collocation": 25,
            "control_points": 10
        }
    });
    std::fs::write(&spec, body.to_string()).unwrap();
    let out = dir.join("out");
    let o = ctp(&[
        "suite",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let lines = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let recs: Vec<ctp::suite::Record> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(
        recs.iter().map(|r| r.case.as_str()).collect::<Vec<_>>(),
        ["sim/s1-d1-s1", "sim/s1-d1-s2"]
    );
    for r in &recs {
        let s = r.simulation.as_ref().expect("a simulation record");
        assert!(r.solved, "{}: {}", r.case, r.message);
        assert_eq!((s.replans, s.failed, s.miss_m.len()), (2, 0, 2));
        assert!(s.min_separation_m.unwrap() > 0.0);
    }
    assert_ne!(
        recs[0].simulation.as_ref().unwrap().miss_m,
        recs[1].simulation.as_ref().unwrap().miss_m
    );
    let rep: ctp::suite::Report =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let g = &rep.simulations[0];
    assert_eq!(
        (g.runs, g.succeeded, g.replans, g.failed_solves),
        (2, 2, 4, 0)
    );
    let miss = g.miss_m.as_ref().unwrap();
    assert_eq!(miss.n, 4);
    assert!(
        miss.min <= miss.p5
            && miss.p5 <= miss.median
            && miss.median <= miss.p95
            && miss.p95 <= miss.max
    );
    assert_eq!(g.latency_ms.as_ref().unwrap().n, 4);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## Closed-loop simulations (Monte Carlo)"),
        "{md}"
    );
}
