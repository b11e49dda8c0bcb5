//! Re-planning in flight: the derived problem (junction, events, errors),
//! warm-started solves through the pipeline, `ctp replan` and
//! `ctp check --parent`.

use ctp::model::scenario::{Scenario, Timing};
use ctp::pipeline::{solve, SolveOptions, SolveReport};
use ctp::replan::{
    derive, exact_remainder, exact_start, kinematics, measured_kinematics, remainder, replan, Event,
};

mod common;
use common::ctp;

fn scenario(n: u8) -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/scenario{n}.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn plan(sc: &Scenario) -> SolveReport {
    let r = solve(sc, &SolveOptions::default()).unwrap();
    assert!(r.success(), "{}", r.verdict());
    r
}

/// A pop-up threat over UCAV2's planned path of scenario 1 (its
/// hemisphere reaches the altitude flown there).
fn pop_up() -> Event {
    Event::Threat {
        name: "POP1".into(),
        center: [13700.0, 19500.0, 0.0],
        radius: 6500.0,
    }
}

#[test]
fn the_remainder_is_the_parent_exactly_and_its_fit_keeps_both_ends() {
    let sc = scenario(1);
    let p = plan(&sc);
    let t = &p.trajectories[0];
    let at = 30.0;
    let tau0 = at / t.duration;
    let ex = exact_remainder(t, tau0, at).unwrap();
    let fit = remainder(t, tau0, at, 20);
    for i in 0..=50 {
        let s = i as f64 / 50.0;
        // the same point in true time: at + s (T - at)
        let old = kinematics(t, tau0 + s * (1.0 - tau0));
        let new = kinematics(&ex, s);
        for c in 0..3 {
            assert!((old.0[c] - new.0[c]).abs() < 1e-6, "position at s = {s}");
            assert!((old.1[c] - new.1[c]).abs() < 1e-8, "velocity at s = {s}");
        }
    }
    for s in [0.0, 1.0] {
        let a = kinematics(&ex, s);
        let b = kinematics(&fit, s);
        for c in 0..3 {
            assert!((a.0[c] - b.0[c]).abs() < 1e-6, "fit position at {s}");
            assert!(
                (a.1[c] - b.1[c]).abs() < 1e-9 * a.1[c].abs().max(1.0),
                "fit velocity at {s}"
            );
            assert!(
                (a.2[c] - b.2[c]).abs() < 1e-8 * a.2[c].abs().max(1.0),
                "fit acceleration at {s}"
            );
        }
    }
}

/// The warm start of a re-plan is the parent's remainder on its exact
/// knots (the junction knot of multiplicity 3, insertions back to the
/// scenario's control points): the same curve and timing at every tau.
#[test]
fn the_warm_start_is_the_parents_remainder_on_its_exact_knots() {
    for n in [1, 2] {
        let sc = scenario(n);
        let p = plan(&sc);
        let at = 30.0;
        let d = derive(&sc, &p.trajectories, Some(&p.multipliers), "", at, &[]).unwrap();
        let m = sc.discretization.control_points;
        let mut near = 0;
        for (t, s) in p.trajectories.iter().zip(&d.init.trajectories) {
            assert_eq!(s.spline.control_points.len(), m);
            assert!(!s.spline.knots.is_uniform());
            assert_eq!(s.duration, t.duration - at);
            let tau0 = at / t.duration;
            let rest = exact_remainder(t, tau0, at).unwrap();
            let first = rest.spline.knots.as_slice()[4] * (m - 3) as f64;
            if first < ctp::replan::MIN_FIRST_SPAN {
                // scenario 2's UCAV2 at 30 s: the junction 1.4 % of a span
                // before a knot of the parent, which the start leaves out;
                // its fit keeps the junction and the end exact
                near += 1;
                for x in [0.0, 1.0] {
                    let (a, b) = (kinematics(t, tau0 + x * (1.0 - tau0)), kinematics(s, x));
                    for c in 0..3 {
                        assert!((a.0[c] - b.0[c]).abs() < 1e-9 * a.0[c].abs().max(1.0));
                        assert!((a.1[c] - b.1[c]).abs() < 1e-9 * a.1[c].abs().max(1.0));
                        assert!((a.2[c] - b.2[c]).abs() < 1e-9 * a.2[c].abs().max(1.0));
                    }
                }
                for i in 0..=400 {
                    let x = i as f64 / 400.0;
                    let (a, b) = (kinematics(t, tau0 + x * (1.0 - tau0)), kinematics(s, x));
                    let d = (0..3).map(|c| (a.0[c] - b.0[c]).powi(2)).sum::<f64>();
                    assert!(d.sqrt() < 1.0, "{} {} m off at {x}", t.name, d.sqrt());
                }
                continue;
            }
            let rel = |a: [f64; 3], b: [f64; 3]| {
                let d = (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt();
                d / b.iter().map(|x| x * x).sum::<f64>().sqrt().max(1.0)
            };
            for i in 0..=400 {
                let x = i as f64 / 400.0;
                let old = kinematics(t, tau0 + x * (1.0 - tau0));
                let new = kinematics(s, x);
                assert!(rel(new.0, old.0) < 1e-12, "{} position at {x}", t.name);
                assert!(rel(new.1, old.1) < 1e-12, "{} velocity at {x}", t.name);
                // the second derivative's rounding grows with the inverse
                // square of the spans
                assert!(
                    rel(new.2, old.2) < 1e-10,
                    "{} acceleration at {x}: {:?} vs {:?}",
                    t.name,
                    new.2,
                    old.2
                );
            }
        }
        assert_eq!(near, n as usize - 1, "scenario {n}");
        // the carried rows: none of the junction's, which are new
        let mu = d.init.multipliers.as_ref().unwrap();
        assert!(mu.rows.iter().all(|(r, _)| !r.contains(".initial.")));
    }
}

#[test]
fn a_pop_up_threat_is_avoided_from_a_continuous_junction() {
    let sc = scenario(1);
    let p = plan(&sc);
    let d = derive(
        &sc,
        &p.trajectories,
        Some(&p.multipliers),
        "sha256:x",
        30.0,
        &[pop_up()],
    )
    .unwrap();
    assert_eq!(d.scenario.threats.last().unwrap().name, "POP1");
    // the warm start is the remainder moved out of the threat: its free
    // control points outside the grown hemisphere, the three at either end
    // (junction and terminal state) those of the remainder
    let Event::Threat { center, radius, .. } = pop_up() else {
        unreachable!()
    };
    let grown = radius * (1.0 + ctp::replan_start::CLEARANCE);
    let mut moved = 0;
    for (s, t) in d.init.trajectories.iter().zip(&p.trajectories) {
        let cps = &s.spline.control_points;
        let m = cps.len();
        // the start before it is moved: on the exact remainder's knots
        let tau0 = 30.0 / t.duration;
        let rest = exact_remainder(t, tau0, 30.0).unwrap();
        let plain = exact_start(t, tau0, &rest, m).unwrap();
        assert_eq!(s.spline.knots, plain.spline.knots);
        for (i, (a, b)) in cps.iter().zip(&plain.spline.control_points).enumerate() {
            if i < 3 || i >= m - 3 {
                assert_eq!(a, b, "{} control point {i}", s.name);
                continue;
            }
            let d = (0..3).map(|c| (a[c] - center[c]).powi(2)).sum::<f64>();
            assert!(
                d.sqrt() >= grown * (1.0 - 1e-12),
                "{} point {i} inside",
                s.name
            );
            moved += usize::from(a != b);
        }
    }
    assert!(moved > 0, "the remainder crosses POP1: the start must move");
    let r = replan(d, &SolveOptions::default(), &mut |_| {}).unwrap();
    // the old remainder flies through the new threat; the re-plan does not
    assert!(!r.parent_remainder.holds());
    assert!(r
        .parent_remainder
        .violations
        .iter()
        .any(|v| v.name.contains("POP1")));
    assert!(r.report.success(), "{}", r.report.verdict());
    // the new plan joins the old one: position, velocity, acceleration
    assert!(r.junction.max() < 1e-9, "{:?}", r.junction);
    // remaining durations: the arrival stays simultaneous
    let t = &r.report.trajectories;
    assert!((t[0].duration - t[1].duration).abs() < 1e-6);
}

#[test]
fn a_lost_aircraft_leaves_the_sequence_and_the_others_are_replanned() {
    let sc = scenario(2);
    let p = plan(&sc);
    let lost = Event::AircraftLost {
        vehicle: "UCAV2".into(),
    };
    let d = derive(&sc, &p.trajectories, None, "sha256:x", 40.0, &[lost]).unwrap();
    assert_eq!(d.scenario.vehicles.len(), 2);
    match &d.scenario.timing {
        Timing::Sequence { order, .. } => assert_eq!(order, &["UCAV1", "UCAV3"]),
        t => panic!("timing {t:?}"),
    }
    let r = replan(d, &SolveOptions::default(), &mut |_| {}).unwrap();
    assert!(r.report.success(), "{}", r.report.verdict());
    assert!(r.junction.max() < 1e-9, "{:?}", r.junction);
    let t = &r.report.trajectories;
    assert!(
        (t[1].duration - t[0].duration - 30.0).abs() < 1e-6,
        "UCAV3 30 s after UCAV1"
    );
}

#[test]
fn a_measured_state_off_the_plan_is_where_the_replan_starts() {
    let sc = scenario(1);
    let p = plan(&sc);
    let tau0 = 30.0 / p.trajectories[0].duration;
    let s = p.trajectories[0].state(tau0, sc.gravity);
    let off = Event::MeasuredState {
        vehicle: "UCAV1".into(),
        position: [s.pos[0] + 120.0, s.pos[1] - 80.0, s.pos[2] + 30.0],
        speed: s.v - 3.0,
        gamma_deg: s.gamma.to_degrees(),
        heading_deg: s.psi.to_degrees() + 1.0,
        controls: None,
    };
    let d = derive(&sc, &p.trajectories, None, "sha256:x", 30.0, &[off]).unwrap();
    let want = measured_kinematics(&d.scenario.vehicles[0], sc.gravity);
    assert_eq!(d.junction[0], want);
    let r = replan(d, &SolveOptions::default(), &mut |_| {}).unwrap();
    assert!(r.report.success(), "{}", r.report.verdict());
    assert!(r.junction.max() < 1e-6, "{:?}", r.junction);
}

/// A measured state beyond the limits (the altitude over h_max climbing,
/// the airspeed over v_max, n_x over its limit) is put on them, its rates
/// turned inward, each value moved named; the mission derived is valid.
#[test]
fn a_measured_state_beyond_the_limits_is_put_on_them_naming_each_value() {
    let sc = scenario(1);
    let p = plan(&sc);
    let tau0 = 30.0 / p.trajectories[0].duration;
    let s = p.trajectories[0].state(tau0, sc.gravity);
    let (hmax, vmax) = (sc.limits.h[1], sc.limits.v[1]);
    let off = Event::MeasuredState {
        vehicle: "UCAV1".into(),
        position: [s.pos[0], s.pos[1], hmax + 12.5],
        speed: vmax + 4.0,
        gamma_deg: 2.0,
        heading_deg: s.psi.to_degrees(),
        controls: Some(ctp::model::scenario::InitialControls {
            mu_deg: 5.0,
            n_x: sc.limits.n_x[1] + 0.1,
            n_h: 1.0,
        }),
    };
    let d = derive(&sc, &p.trajectories, None, "sha256:x", 30.0, &[off]).unwrap();
    let v = &d.scenario.vehicles[0];
    assert_eq!(v.initial_position[2], hmax);
    assert_eq!(v.initial_speed, vmax);
    assert_eq!(v.initial_gamma_deg, 0.0);
    // v' = g (n_x - sin gamma) <= 0, h'' <= 0 at gamma = 0
    assert!(v.initial_controls.n_x <= 0.0, "{:?}", v.initial_controls);
    assert!(v.initial_controls.n_h * v.initial_controls.mu_rad().cos() <= 1.0 + 1e-12);
    let all = d.notes.join("; ");
    for want in [
        "UCAV1 altitude",
        "UCAV1 airspeed",
        "UCAV1 gamma 2.000 -> 0 deg",
        "UCAV1 n_x",
    ] {
        assert!(all.contains(want), "`{want}` in {all}");
    }
    assert_eq!(d.junction[0], measured_kinematics(v, sc.gravity));
    // the notes go into the written plan's record
    assert_eq!(d.record.notes, d.notes);
    let rec = serde_json::to_value(&d.record).unwrap();
    assert_eq!(rec["notes"].as_array().map(Vec::len), Some(d.notes.len()));
}

#[test]
fn impossible_replans_are_refused_naming_the_cause() {
    let sc = scenario(1);
    let p = plan(&sc);
    let err = |at: f64, ev: Vec<Event>| {
        derive(&sc, &p.trajectories, None, "sha256:x", at, &ev)
            .expect_err("refused")
            .to_string()
    };
    assert!(err(1e4, vec![]).contains("releases at"));
    assert!(err(f64::NAN, vec![]).contains("--at"));
    let e = err(
        30.0,
        vec![Event::AircraftLost {
            vehicle: "UCAV9".into(),
        }],
    );
    assert!(e.contains("event 1") && e.contains("UCAV9"), "{e}");
    let e = err(
        30.0,
        vec![Event::Threat {
            name: "TH1".into(),
            center: [0.0; 3],
            radius: 10.0,
        }],
    );
    assert!(e.contains("TH1") && e.contains("exists"), "{e}");
}

#[test]
fn replan_then_check_with_its_parent_from_the_command_line() {
    let d = common::tmp("cli");
    let plan = d.join("plan.json");
    let new = d.join("new.json");
    let ev = d.join("pop.json");
    std::fs::write(&ev, serde_json::to_string(&pop_up()).unwrap()).unwrap();
    let (s, pl, nw, e) = (
        "scenarios/scenario1.json",
        plan.to_str().unwrap(),
        new.to_str().unwrap(),
        ev.to_str().unwrap(),
    );
    let o = ctp(&["solve", s, "--quiet", "--out", pl]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = ctp(&[
        "replan", s, pl, "--at", "30", "--event", e, "--quiet", "--out", nw,
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("no longer meets the new mission"), "{out}");
    let o = ctp(&["check", s, nw, "--parent", pl]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("junction with the parent") && out.contains("check holds"));
    // the re-plan is written on the knots it was solved on (the exact
    // remainder's), and the KKT residual is that of its NLP on them
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&new).unwrap()).unwrap();
    let knots: Vec<f64> = serde_json::from_value(file["vehicles"][0]["knots"].clone()).unwrap();
    let m = knots.len() - 4;
    assert_ne!(knots, ctp::model::bspline::Knots::new(m).as_slice());
    let kkt = out
        .lines()
        .find(|l| l.contains("KKT residual"))
        .unwrap_or("");
    assert!(kkt.ends_with(": holds"), "{out}");
    // without its parent, a re-plan cannot be checked: exit 2, saying why
    let o = ctp(&["check", s, nw]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--parent"));
    // a parent that is not the one re-planned is refused
    let other = d.join("other.json");
    let mut text = std::fs::read_to_string(&plan).unwrap();
    text.push('\n');
    std::fs::write(&other, text).unwrap();
    let o = ctp(&["check", s, nw, "--parent", other.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("SHA-256"));
    // warm start of a solve from a solution file
    let o = ctp(&["solve", s, "--quiet", "--init", pl]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_warm_start_from_its_own_solution_reproduces_it_in_one_iteration() {
    // the solution's refinement rows are carried by name (`[tau=x]`) with
    // its multipliers: the start is the optimum of the same NLP
    let sc = scenario(1);
    let p = plan(&sc);
    let opts = SolveOptions {
        multiresolution: false,
        init: Some(ctp::pipeline::Init {
            trajectories: p.trajectories.clone(),
            multipliers: Some(p.multipliers.clone()),
        }),
        ..SolveOptions::default()
    };
    let w = solve(&sc, &opts).unwrap();
    assert!(w.success(), "{}", w.verdict());
    assert!(w.iterations() <= 2, "{} iterations", w.iterations());
    assert!(w.refinement_points > 0);
    let rel = (w.check.objective - p.check.objective).abs() / p.check.objective;
    assert!(
        rel < 1e-7,
        "J {} vs {}",
        w.check.objective,
        p.check.objective
    );
}

#[test]
fn the_parents_refinement_rows_are_carried_onto_the_remainder() {
    let sc = scenario(2);
    let p = plan(&sc);
    let at = 30.0;
    let d = derive(&sc, &p.trajectories, Some(&p.multipliers), "", at, &[]).unwrap();
    let carried = d.init.multipliers.unwrap();
    let mut n = 0;
    for (name, l) in &p.multipliers.rows {
        let Some((base, x)) = name.strip_suffix(']').and_then(|h| h.rsplit_once("[tau=")) else {
            continue;
        };
        let v = &base[..base.find('.').unwrap_or(base.len())];
        let Some(t) = p.trajectories.iter().find(|t| t.name == v) else {
            continue; // a pairwise row
        };
        let tau0 = at / t.duration;
        let x: f64 = x.parse().unwrap();
        if x <= tau0 {
            continue; // flown
        }
        let want = format!("{base}[tau={:.6}]", (x - tau0) / (1.0 - tau0));
        assert!(
            carried.rows.iter().any(|(r, m)| *r == want && m == l),
            "{name} -> {want}"
        );
        n += 1;
    }
    assert!(n > 10, "{n} refinement rows after the junction");
    // the junction's conditions are new: no initial row is carried
    assert!(carried.rows.iter().all(|(r, _)| !r.contains(".initial.")));
    assert!(carried.rows.iter().any(|(r, _)| r.contains(".terminal.")));
}

#[test]
fn a_planned_state_on_a_limit_starts_a_valid_replan() {
    // scenario 1's UCAV2 flies at v_max at 20 s, within the solve's
    // tolerance above it: the derived start is put on the limit
    let sc = scenario(1);
    let p = plan(&sc);
    let d = derive(&sc, &p.trajectories, None, "", 20.0, &[]).unwrap();
    let v = &d.scenario.vehicles[1];
    assert!(v.initial_speed <= sc.limits.v[1], "{}", v.initial_speed);
    let j = kinematics(&p.trajectories[1], 20.0 / p.trajectories[1].duration);
    assert_eq!(d.junction[1].position, j.0);
}

#[test]
fn the_flown_part_terms_match_finite_differences() {
    use ctp::autodiff::check::check_nlp;
    use ctp::autodiff::Nlp;
    let sc = scenario(2);
    let p = plan(&sc);
    let d = derive(&sc, &p.trajectories, None, "", 30.0, &[]).unwrap();
    assert_eq!(
        d.terms.names(),
        vec!["J_t.flown".to_string(), "J_prd.flown".to_string()]
    );
    // the objective alone: the built-in costs weighed 0, no multipliers
    let mut sc0 = d.scenario.clone();
    sc0.weights.time = 0.0;
    sc0.weights.radar = 0.0;
    sc0.weights.damage = 0.0;
    let opts = SolveOptions {
        collocation: Some(10),
        terms: d.terms.clone(),
        ..SolveOptions::default()
    };
    let mut p4 = ctp::pipeline::problem4(&sc0, &opts).unwrap();
    p4.set_knots_of(&d.init.trajectories).unwrap();
    let nlp = p4.build(&d.init.trajectories).unwrap();
    let x = nlp.initial_point().to_vec();
    assert!(nlp.objective(&x) != 0.0);
    let rep = check_nlp(&nlp, &x, 0.7, &vec![0.0; nlp.num_cons()], 1e-6, None);
    assert!(rep.gradient < 1e-6 && rep.hessian < 1e-6, "{rep:?}");
}

#[test]
fn a_replan_without_events_keeps_the_parents_remainder_and_objective() {
    // the objective is the mission's over the whole flight: the parent's
    // remainder is the re-plan's optimum (up to the discretization)
    for n in [1, 2] {
        let sc = scenario(n);
        let p = plan(&sc);
        let d = derive(&sc, &p.trajectories, Some(&p.multipliers), "", 30.0, &[]).unwrap();
        let r = replan(d, &SolveOptions::default(), &mut |_| {}).unwrap();
        assert!(r.parent_remainder.holds());
        assert!(r.report.success(), "{}", r.report.verdict());
        // the start on the exact remainder's knots meets the rows of the
        // first NLP (the re-fit onto uniform knots starts 5.6e-2 out on
        // scenario 1, 0.107 on scenario 2); scenario 2's UCAV2 starts on
        // the fit that leaves out the knot just after its junction
        let first = &r.report.stages[0].history[0];
        assert!(
            first.primal_infeasibility < [1e-5, 1e-2][n as usize - 1],
            "scenario {n}: the start is {} out",
            first.primal_infeasibility
        );
        assert!(r.junction.max() < 1e-9, "{:?}", r.junction);
        // the same J up to the discretization (the remainder's grid and
        // control points are finer in true time), and no worse; the
        // remainder's own objective would be several percent lower
        let (j, jp) = (r.report.check.objective, p.check.objective);
        assert!(
            j <= jp + 1e-6 && j > jp * (1.0 - 1e-3),
            "scenario {n}: J {j} vs {jp}"
        );
        for (a, b) in r.report.trajectories.iter().zip(&p.trajectories) {
            assert!((a.duration + 30.0 - b.duration).abs() < 1e-2 * b.duration);
        }
    }
}
