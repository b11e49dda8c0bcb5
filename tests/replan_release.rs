//! Re-planning after a release (`ctp_pipeline::replan_release`): the
//! released aircraft leaves the remainder, the next one of the sequence is
//! held against its recorded release, `ctp replan` and `ctp check
//! --parent` on scenario 2 after UCAV1's release.

use ctp::model::scenario::{Scenario, Timing};
use ctp::pipeline::{solve, SolveOptions};
use ctp::replan::{derive, derive_after, replan, Anchor, Event};

mod common;
use common::{ctp, text, tmp};

fn scenario2() -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/scenario2.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn durations(t: &[ctp::model::Trajectory]) -> Vec<(String, f64)> {
    t.iter().map(|t| (t.name.clone(), t.duration)).collect()
}

#[test]
fn a_replan_after_the_first_release_holds_the_sequence_against_it() {
    let sc = scenario2();
    let p = solve(&sc, &SolveOptions::default()).unwrap();
    assert!(p.success(), "{}", p.verdict());
    let t = durations(&p.trajectories);
    let (first, t1) = t
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .cloned()
        .unwrap();
    let at = t1 + 5.0;
    let d = derive(&sc, &p.trajectories, Some(&p.multipliers), "", at, &[]).unwrap();
    // the released aircraft leaves; the record says when it released
    assert!(d.scenario.vehicle_index(&first).is_none());
    assert_eq!(d.record.released.len(), 1);
    assert_eq!(d.record.released[0].vehicle, first);
    assert_eq!(d.record.released[0].release_s, t1);
    let a = d.anchor.clone().expect("an anchor to the release");
    assert_eq!(a.after, first);
    assert!((a.release_s - (t1 - at)).abs() < 1e-12);
    let Timing::Sequence {
        order, interval_s, ..
    } = &d.scenario.timing
    else {
        panic!("still a sequence: {:?}", d.scenario.timing)
    };
    assert_eq!(order.len(), 2);
    let interval = *interval_s;
    assert!(d
        .terms
        .names()
        .contains(&"timing.after_release".to_string()));
    let next = order[0].clone();
    let rr = replan(d, &SolveOptions::default(), &mut |_| {}).unwrap();
    assert!(rr.report.success(), "{}", rr.report.verdict());
    assert!(rr.junction.max() < 1e-6, "{:?}", rr.junction);
    // the remainder releases `interval` after the recorded release, in
    // true time, and the rest of the sequence follows
    let new = durations(&rr.report.trajectories);
    let t2 = new.iter().find(|(n, _)| *n == next).unwrap().1 + at;
    assert!((t2 - t1 - interval).abs() < 1e-3, "{t2} - {t1}");
    // the parent met the remainder's mission as it stood
    assert!(
        rr.parent_remainder.holds(),
        "{:?}",
        rr.parent_remainder.violations
    );

    // a later re-plan of that remainder keeps the anchor when carried
    let t2r = t2 - at;
    let at2 = 0.5 * t2r;
    let d2 = derive_after(
        &rr.replan.scenario,
        &rr.report.trajectories,
        None,
        "",
        at2,
        &[],
        rr.replan.anchor.as_ref(),
    )
    .unwrap();
    let a2 = d2.anchor.clone().unwrap();
    assert!((a2.release_s - (t1 - at - at2)).abs() < 1e-9);
    assert_eq!(d2.record.anchor, rr.replan.anchor);
}

#[test]
fn impossible_timing_after_a_release_is_refused_naming_it() {
    let sc = scenario2();
    let p = solve(&sc, &SolveOptions::default()).unwrap();
    let t = durations(&p.trajectories);
    let t1 = t.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    let tl = t.iter().map(|x| x.1).fold(0.0, f64::max);
    let err = |at: f64, ev: &[Event], a: Option<&Anchor>| {
        derive_after(&sc, &p.trajectories, None, "", at, ev, a)
            .expect_err("refused")
            .to_string()
    };
    let e = err(tl + 1.0, &[], None);
    assert!(e.contains("every aircraft has released"), "{e}");
    // a simultaneous arrival after a release cannot hold
    let simultaneous = Event::Timing {
        timing: Timing::Simultaneous,
    };
    let ok = derive(&sc, &p.trajectories, None, "", t1 + 1.0, &[simultaneous]).unwrap();
    assert!(
        ok.anchor.is_none(),
        "a timing event sets the coordination anew"
    );
    let mut sim = sc.clone();
    sim.timing = Timing::Simultaneous;
    let e = derive(&sim, &p.trajectories, None, "", t1 + 1.0, &[])
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("simultaneous") && e.contains("released at"),
        "{e}"
    );
    // an anchored release that is already past
    let past = Anchor {
        after: "UCAV0".into(),
        release_s: -100.0,
        interval_s: 30.0,
        tight: true,
    };
    let mut one = sc.clone();
    one.timing = Timing::Sequence {
        order: one.vehicles.iter().map(|v| v.name.clone()).collect(),
        interval_s: 30.0,
        tight: true,
    };
    let e = derive_after(&one, &p.trajectories, None, "", 10.0, &[], Some(&past))
        .expect_err("refused")
        .to_string();
    assert!(e.contains("must release") && e.contains("UCAV0"), "{e}");
}

#[test]
fn ctp_replan_after_the_first_release_passes_check_with_parent() {
    let d = tmp("release");
    let plan = d.join("plan.json");
    let new = d.join("new.json");
    let s = "scenarios/scenario2.json";
    let o = ctp(&["solve", s, "--out", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let sol: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let t1 = sol["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["duration_s"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    let at = format!("{}", (t1 + 3.0).round());
    let o = ctp(&[
        "replan",
        s,
        plan.to_str().unwrap(),
        "--at",
        &at,
        "--out",
        new.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&new).unwrap()).unwrap();
    assert_eq!(rec["replan"]["released"][0]["vehicle"], "UCAV1");
    assert_eq!(rec["vehicles"].as_array().unwrap().len(), 2);
    let o = ctp(&[
        "check",
        s,
        new.to_str().unwrap(),
        "--parent",
        plan.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        rec["terms"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t == "timing.after_release"),
        "{}",
        rec["terms"]
    );
}
