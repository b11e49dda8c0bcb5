use super::*;
use ctp_solvers::Registry;
use std::path::Path;

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

#[test]
fn profile_of_synthetic_times() {
    // A solves p1 (1), p2 (3), p3 (4); B solves p1 (2), p2 (3); nobody p4.
    let v = vec![
        vec![Some(1.0), Some(2.0)],
        vec![Some(3.0), Some(3.0)],
        vec![Some(4.0), None],
        vec![None, None],
    ];
    let p = performance_profile("time", &names(&["A", "B"]), &v);
    assert_eq!(p.problems, 4);
    // A: ratios 1, 1, 1 -> rho(1) = 3/4
    assert_eq!(p.curves[0].points, vec![(1.0, 0.75)]);
    // B: ratios 1 (p2), 2 (p1) -> rho(1) = 1/4, rho(2) = 2/4
    assert_eq!(p.curves[1].points, vec![(1.0, 0.25), (2.0, 0.5)]);
    assert_eq!(p.rho(1, 1.5), 0.25);
    assert_eq!(p.rho(1, 2.0), 0.5);
    assert_eq!(p.rho(1, f64::INFINITY), 0.5);
    assert_eq!(p.rho(0, 0.5), 0.0);
    assert_eq!(p.max_ratio, 2.0);
}

#[test]
fn profile_starts_at_zero_when_never_best() {
    // C is never the best: 4/2 = 2 and 9/3 = 3.
    let v = vec![vec![Some(2.0), Some(4.0)], vec![Some(3.0), Some(9.0)]];
    let p = performance_profile("time", &names(&["A", "C"]), &v);
    assert_eq!(p.curves[1].points, vec![(1.0, 0.0), (2.0, 0.5), (3.0, 1.0)]);
    assert_eq!(p.curves[0].points, vec![(1.0, 1.0)]);
    assert_eq!(p.max_ratio, 3.0);
}

#[test]
fn shifted_geometric_mean_by_hand() {
    // (1+1)(3+1)(7+1) = 64, cube root 4, minus 1 = 3
    let g = shifted_geometric_mean(&[1.0, 3.0, 7.0], 1.0);
    assert!((g - 3.0).abs() < 1e-12, "{g}");
    // shift 0: the geometric mean, sqrt(2 * 8) = 4
    assert!((shifted_geometric_mean(&[2.0, 8.0], 0.0) - 4.0).abs() < 1e-12);
    assert!(shifted_geometric_mean(&[], 1.0).is_nan());
}

fn parse(text: &str) -> Result<Spec, String> {
    Spec::parse(text, "t.json", Path::new("."), &Registry::builtin()).map_err(|e| e.to_string())
}

#[test]
fn spec_expands_in_order() {
    let s = parse(
        r#"{"name": "t", "backends": ["sqp", "alm"],
            "settings": {"time_limit_s": 5, "max_iter": 50, "refine": false,
                         "options": {"sqp": {"qp": "clarabel"}}},
            "generated": [{"name": "g", "vehicles": [2, 3], "seeds": 1,
                           "collocation": [10], "control_points": 8}]}"#,
    )
    .unwrap();
    let ids: Vec<String> = s
        .runs
        .iter()
        .map(|r| format!("{}:{}", r.case, r.backend))
        .collect();
    assert_eq!(
        ids,
        [
            "g/n2-s1-nc10-m8:sqp",
            "g/n2-s1-nc10-m8:alm",
            "g/n3-s1-nc10-m8:sqp",
            "g/n3-s1-nc10-m8:alm"
        ]
    );
    let r = &s.runs[0];
    assert_eq!(r.settings.time_limit_s, 5.0);
    assert_eq!(r.settings.max_iter, 50);
    assert!(!r.settings.refine && r.settings.multiresolution);
    assert_eq!(r.settings.options, vec![("qp".into(), "clarabel".into())]);
    assert!(s.runs[1].settings.options.is_empty());
    assert_eq!(s.cases(), ["g/n2-s1-nc10-m8", "g/n3-s1-nc10-m8"]);
    assert!(r.scenario_hash.starts_with("sha256:"));
    assert_ne!(r.scenario_hash, s.runs[2].scenario_hash);
    assert_ne!(r.fingerprint(), s.runs[1].fingerprint());
    assert!(r.settings.budget.is_unlimited());
}

/// `settings.budget` reaches every run's backend settings and the
/// fingerprint; without it the fingerprint is the one of a spec that never
/// had the field.
#[test]
fn spec_budget_stops_the_runs() {
    let text = |b: &str| {
        format!(
            r#"{{"name": "t", "backends": ["sqp"], "settings": {{"time_limit_s": 5{b}}},
                "generated": [{{"name": "g", "vehicles": 2, "seeds": 1,
                               "collocation": 10, "control_points": 8}}]}}"#
        )
    };
    let free = parse(&text("")).unwrap();
    let s = parse(&text(r#", "budget": {"objective": 40, "hessian": 7}"#)).unwrap();
    let r = &s.runs[0];
    assert_eq!(r.settings.budget.objective, Some(40));
    assert_eq!(r.settings.budget.hessian, Some(7));
    let o = r.options(&Registry::builtin());
    assert_eq!(o.settings.budget, r.settings.budget);
    assert_ne!(r.fingerprint(), free.runs[0].fingerprint());
    assert!(!serde_json::to_string(&free.runs[0])
        .unwrap()
        .contains("budget"));
}

#[test]
fn spec_errors_name_the_field() {
    let base = r#""name": "t", "backends": ["sqp"]"#;
    let fam = r#""name": "g", "vehicles": 2, "seeds": 1, "collocation": 10, "control_points": 8"#;
    let fam_list = format!("\"generated\": [{{{fam}}}]");
    let cases: Vec<(String, &str)> = vec![
        ("{".into(), "suite spec t.json: EOF"),
        (r#"{"backends": ["sqp"], "generated": []}"#.into(), "t.json: name: missing"),
        (r#"{"name": "t", "generated": []}"#.into(), "backends: missing"),
        (r#"{"name": "t", "backends": ["nope"]}"#.into(), "backends[0]: "),
        (r#"{"name": "t", "backends": ["sqp", "sqp"]}"#.into(), "backends[1]: duplicate"),
        (format!("{{{base}}}"), "no cases"),
        (format!("{{{base}, \"colour\": 1}}"), "colour: unknown field"),
        (
            format!("{{{base}, \"settings\": {{\"time_limit_s\": -1}}}}"),
            "settings.time_limit_s: must be a positive number",
        ),
        (
            format!("{{{base}, \"settings\": {{\"max_iter\": \"many\"}}}}"),
            "settings.max_iter: expected a positive integer",
        ),
        (
            format!("{{{base}, \"settings\": {{\"refine\": 1}}}}"),
            "settings.refine: expected true or false",
        ),
        (
            format!("{{{base}, \"settings\": {{\"budget\": {{\"hessian\": 0}}}}}}"),
            "settings.budget.hessian: expected a positive integer",
        ),
        (
            format!("{{{base}, \"settings\": {{\"budget\": {{\"hessians\": 5}}}}}}"),
            "settings.budget.hessians: unknown field",
        ),
        (
            format!("{{{base}, \"settings\": {{\"options\": {{\"alm\": {{}}}}}}}}"),
            "settings.options.alm: not one of the suite's backends",
        ),
        (
            format!("{{{base}, {fam_list}, \"settings\": {{\"options\": {{\"sqp\": {{\"qp\": \"simplex\"}}}}}}}}"),
            "settings.options.sqp: ",
        ),
        (
            format!("{{{base}, \"generated\": [{{{fam}, \"vehicle\": 3}}]}}"),
            "generated[0].vehicle: unknown field",
        ),
        (
            format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"seeds\": 1, \"collocation\": 10, \"control_points\": 8}}]}}"),
            "generated[0].vehicles: missing",
        ),
        (
            format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"vehicles\": [2, \"3\"], \"seeds\": 1, \"collocation\": 10, \"control_points\": 8}}]}}"),
            "generated[0].vehicles[1]: expected an integer >= 1, got \"3\"",
        ),
        (
            format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"vehicles\": [], \"seeds\": 1, \"collocation\": 10, \"control_points\": 8}}]}}"),
            "generated[0].vehicles: must not be an empty list",
        ),
        (
            format!("{{{base}, \"generated\": [{{\"name\": \"g\", \"vehicles\": 2, \"seeds\": 1, \"collocation\": 10, \"control_points\": 2}}]}}"),
            "generated[0].control_points: expected an integer >= 4, got 2",
        ),
        (
            format!("{{{base}, \"generated\": [{{{fam}}}, {{{fam}}}]}}"),
            "case `g/n2-s1-nc10-m8` appears twice",
        ),
        (
            format!("{{{base}, \"scenarios\": [{{\"path\": \"no/such.json\"}}]}}"),
            "scenarios[0].path: cannot read scenario file",
        ),
    ];
    for (text, want) in cases {
        let e = parse(&text).expect_err(&text);
        assert!(e.contains(want), "{text}\n  gave: {e}\n  want: {want}");
        assert!(e.starts_with("suite spec t.json: "), "{e}");
    }
}

#[test]
fn scenario_files_count_by_content_not_path_spelling() {
    let spec = |base: &str, path: &str| {
        Spec::parse(
            &format!(
                r#"{{"name": "f", "backends": ["sqp"],
                    "scenarios": [{{"path": "{path}", "collocation": [10, 20]}}]}}"#
            ),
            "f.json",
            Path::new(base),
            &Registry::builtin(),
        )
        .unwrap()
    };
    let a = spec(".", "../scenarios/scenario1.json");
    let b = spec("../scenarios", "scenario1.json");
    assert_eq!(
        a.cases(),
        ["file/scenario1-nc10-m20", "file/scenario1-nc20-m20"]
    );
    assert_eq!(a.runs[0].fingerprint(), b.runs[0].fingerprint());
    assert_ne!(a.runs[0].fingerprint(), a.runs[1].fingerprint());
    match &a.runs[0].source {
        Source::File { path } => assert!(Path::new(path).is_absolute(), "{path}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(a.runs[0].control_points, None);
}

fn rec(case: &str, backend: &str, solved: bool, t: f64, it: usize) -> Record {
    let run = Run {
        case: case.into(),
        backend: backend.into(),
        source: Source::Generated {
            vehicles: 2,
            seed: 1,
            layout: Default::default(),
            arrival: Default::default(),
        },
        collocation: Some(10),
        control_points: Some(8),
        settings: RunSettings {
            time_limit_s: 10.0,
            max_iter: 10,
            ..RunSettings::default()
        },
        scenario_hash: "h".into(),
        simulate: None,
    };
    let mut r = Record::failed(&run, if solved { "converged" } else { "stalled" }, "");
    r.solved = solved;
    r.check_holds = Some(solved);
    r.solve_time_s = t;
    r.iterations = it;
    r.objective = Some(1.0);
    r
}

#[test]
fn failure_labels() {
    let mut r = rec("c", "sqp", true, 1.0, 1);
    assert_eq!(r.failure(), None);
    r.solved = false;
    assert_eq!(r.failure().as_deref(), Some("unfinished"));
    r.status = "converged".into();
    r.check_holds = Some(false);
    assert_eq!(r.failure().as_deref(), Some("check_fails"));
    r.status = "time_limit".into();
    assert_eq!(r.failure().as_deref(), Some("time_limit"));
}

#[test]
fn report_tables_by_hand() {
    let mut spec = parse(
        r#"{"name": "t", "backends": ["sqp", "alm"], "settings": {"time_limit_s": 10},
            "generated": [{"name": "g", "vehicles": [1, 2], "seeds": 1,
                           "collocation": 10, "control_points": 8}]}"#,
    )
    .unwrap();
    for r in &mut spec.runs {
        r.settings.time_limit_s = 10.0;
    }
    let ids = spec.cases();
    // case 1: sqp 1 s (5 it), alm 3 s (2 it); case 2: sqp stalled, alm 7 s (4 it)
    let mut recs = vec![
        rec(&ids[0], "sqp", true, 1.0, 5),
        rec(&ids[0], "alm", true, 3.0, 2),
        rec(&ids[1], "sqp", false, 0.5, 9),
        rec(&ids[1], "alm", true, 7.0, 4),
    ];
    for (r, run) in recs.iter_mut().zip(&spec.runs) {
        r.fingerprint = run.fingerprint();
    }
    let (sel, dropped) = select(&spec, &recs);
    assert_eq!(dropped, 0);
    let rep = Report::new(&spec, &sel);
    let sqp = &rep.backend_rows[0];
    assert_eq!((sqp.solved, sqp.runs), (1, 2));
    assert_eq!(sqp.solved_pct, 50.0);
    // sqp: 1 s and the 10 s limit: sqrt(2 * 11) - 1
    assert!((sqp.sgm_time_s - (22f64.sqrt() - 1.0)).abs() < 1e-12);
    assert_eq!(sqp.failures.get("stalled"), Some(&1));
    // only case 1 is solved by both
    assert!((sqp.sgm_time_common_s - 1.0).abs() < 1e-12);
    let alm = &rep.backend_rows[1];
    // alm: (3+1)(7+1) = 32 -> sqrt(32) - 1
    assert!((alm.sgm_time_s - (32f64.sqrt() - 1.0)).abs() < 1e-12);
    assert!(alm.failures.is_empty());
    assert_eq!(alm.mean_iterations_common, 2.0);
    // time: case 1 sqp best (alm ratio 3); case 2 only alm
    assert_eq!(rep.profile_time.curves[0].points, vec![(1.0, 0.5)]);
    assert_eq!(
        rep.profile_time.curves[1].points,
        vec![(1.0, 0.5), (3.0, 1.0)]
    );
    // iterations: case 1 alm best (sqp ratio 2.5); case 2 alm
    assert_eq!(
        rep.profile_iterations.curves[0].points,
        vec![(1.0, 0.0), (2.5, 0.5)]
    );
    assert_eq!(rep.profile_iterations.curves[1].points, vec![(1.0, 1.0)]);
    let md = rep.markdown();
    assert!(md.contains("| sqp | 1/2 | 50.0 |"), "{md}");
    assert!(md.contains("stalled: 1"), "{md}");
    let svg = profile_svg(&rep.profile_time, "t & <profile>").unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(
        svg.contains("t &amp; &lt;profile&gt;"),
        "the title, escaped"
    );
    // one curve per backend (solid sqp, dashed alm), each in the legend;
    // no dotted line: no worse optima
    for (backend, colour) in [("sqp", "#1F77B4"), ("alm", "#D62728")] {
        assert!(svg.contains(&format!("\n{backend}\n</text>")), "{svg}");
        assert!(svg.contains(&format!("stroke=\"{colour}\"")), "{svg}");
    }
    assert!(!svg.contains("with worse optima"));
    assert!(svg.contains("\n2 cases\n</text>"));
    // a record of other settings is not this run's
    recs[0].fingerprint = "other".into();
    let (sel, dropped) = select(&spec, &recs);
    assert_eq!(dropped, 1);
    assert!(sel[0].is_none());
    assert_eq!(pending(&spec, &recs).len(), 1);
    let rep = Report::new(&spec, &sel);
    assert_eq!(rep.backend_rows[0].failures.get("missing"), Some(&1));
}

#[test]
fn quality_rule_and_evaluation_budget_in_the_report() {
    let mut spec = parse(
        r#"{"name": "q", "backends": ["sqp", "alm"],
            "report": {"objective_rtol": 1e-3, "max_evaluations": {"hessian": 50}},
            "generated": [{"name": "g", "vehicles": [1, 2], "seeds": 1,
                           "collocation": 10, "control_points": 8}]}"#,
    )
    .unwrap();
    for r in &mut spec.runs {
        r.settings.time_limit_s = 10.0;
    }
    assert_eq!(spec.report.objective_rtol, 1e-3);
    assert_eq!(spec.report.max_evaluations.hessian, Some(50));
    let ids = spec.cases();
    // case 1: alm converged 1 % worse; case 2: alm best but over the
    // Hessian budget, so the sqp's J is the best that counts
    let mut recs = vec![
        rec(&ids[0], "sqp", true, 1.0, 5),
        rec(&ids[0], "alm", true, 2.0, 5),
        rec(&ids[1], "sqp", true, 1.0, 5),
        rec(&ids[1], "alm", true, 2.0, 5),
    ];
    recs[1].objective = Some(1.01);
    recs[2].objective = Some(1.0005);
    recs[3].objective = Some(0.9);
    recs[3].evaluations = [60, 60, 60, 60, 60];
    for (r, run) in recs.iter_mut().zip(&spec.runs) {
        r.fingerprint = run.fingerprint();
    }
    let (sel, _) = select(&spec, &recs);
    let rep = Report::new(&spec, &sel);
    assert_eq!(rep.case_rows[0].verdicts, ["solved", "worse_optimum"]);
    assert_eq!(rep.case_rows[0].best_objective, Some(1.0));
    assert!((rep.case_rows[0].objective_gap[1].unwrap() - 0.01).abs() < 1e-12);
    assert_eq!(rep.case_rows[1].verdicts, ["solved", "evaluation_budget"]);
    assert_eq!(rep.case_rows[1].best_objective, Some(1.0005));
    let alm = &rep.backend_rows[1];
    assert_eq!((alm.solved, alm.worse_optima), (0, 1));
    assert_eq!(alm.failures.get("evaluation_budget"), Some(&1));
    // the profile counts solved runs; the dotted curve worse optima too
    assert_eq!(rep.profile_time.rho(1, f64::INFINITY), 0.0);
    assert_eq!(
        rho(&rep.profile_time.converged_curves[1], f64::INFINITY),
        0.5
    );
    let svg = profile_svg(&rep.profile_time, "t").unwrap();
    assert!(svg.contains("with worse optima"), "{svg}");
    let md = rep.markdown();
    assert!(md.contains("| alm | 0/2 | 0.0 | 1 |"), "{md}");
    assert!(
        md.contains("worse_optimum") && md.contains("+1.0e-2"),
        "{md}"
    );
    assert!(md.contains("Evaluation budget (a run above it is not solved): Hessian 50"));
}

#[test]
fn new_settings_keep_old_fingerprints_and_have_spec_errors() {
    // defaults are not serialized: a run's fingerprint without repeats or
    // mode is the one it had before these settings existed
    let s = parse(
        r#"{"name": "t", "backends": ["sqp"],
            "generated": [{"name": "g", "vehicles": 1, "seeds": 1, "collocation": 10, "control_points": 8}]}"#,
    )
    .unwrap();
    let text = serde_json::to_string(&s.runs[0]).unwrap();
    assert!(
        !text.contains("repeats") && !text.contains("mode"),
        "{text}"
    );
    let r = parse(
        r#"{"name": "t", "backends": ["sqp"], "settings": {"repeats": 3, "mode": "single_nlp"},
            "generated": [{"name": "g", "vehicles": 1, "seeds": 1, "collocation": 10, "control_points": 8}]}"#,
    )
    .unwrap();
    assert_eq!(r.runs[0].settings.repeats, 3);
    assert_eq!(r.mode(), crate::quality::Mode::SingleNlp);
    assert_ne!(r.runs[0].fingerprint(), s.runs[0].fingerprint());
    let fam = r#""generated": [{"name": "g", "vehicles": 1, "seeds": 1, "collocation": 10, "control_points": 8}]"#;
    for (extra, want) in [
        (
            r#""settings": {"mode": "fast"}"#,
            "settings.mode: unknown variant `fast`",
        ),
        (
            r#""settings": {"repeats": 0}"#,
            "settings.repeats: expected a positive integer",
        ),
        (
            r#""report": {"objective_rtol": -1}"#,
            "report.objective_rtol: must be a non-negative number",
        ),
        (
            r#""report": {"max_evaluations": {"hessians": 3}}"#,
            "report.max_evaluations.hessians: unknown field",
        ),
        (
            r#""report": {"sgm_shift_s": "1"}"#,
            "report.sgm_shift_s: expected a number, got a string",
        ),
    ] {
        let text = format!(r#"{{"name": "t", "backends": ["sqp"], {extra}, {fam}}}"#);
        let e = parse(&text).unwrap_err();
        assert!(e.contains(want), "{e}\n want {want}");
    }
}

/// `layout`, `arrival` and `settings.sweep` reach the runs; without them a
/// run's fingerprint is the one of a spec that never had the fields.
#[test]
fn spec_layout_and_sweep() {
    let fam = |extra: &str| {
        format!(
            r#"{{"name": "t", "backends": ["sqp"]{extra},
                "generated": [{{"name": "g", "vehicles": 3, "seeds": 1, "collocation": 10,
                                "control_points": 8, "layout": "crossing", "arrival": "sequence"}},
                              {{"name": "l", "vehicles": 3, "seeds": 1, "collocation": 10,
                                "control_points": 8}}]}}"#
        )
    };
    let s = parse(&fam("")).unwrap();
    let sc = s.runs[0].scenario().unwrap();
    assert_eq!(sc.name, "generated-crossing-sequence-n3-s1");
    assert_eq!(s.runs[1].scenario().unwrap().name, "generated-n3-s1");
    let lanes = serde_json::to_string(&s.runs[1]).unwrap();
    assert!(
        !lanes.contains("layout") && !lanes.contains("arrival") && !lanes.contains("sweep"),
        "{lanes}"
    );
    let w = parse(&fam(r#", "settings": {"sweep": 200}"#)).unwrap();
    assert_eq!(w.runs[0].settings.sweep, Some(200));
    assert_ne!(w.runs[1].fingerprint(), s.runs[1].fingerprint());
    for (extra, want) in [
        (
            r#", "settings": {"sweep": 0}"#,
            "settings.sweep: expected a positive integer",
        ),
        (
            r#", "settings": {"sweep": true}"#,
            "settings.sweep: expected a positive integer",
        ),
    ] {
        let e = parse(&fam(extra)).unwrap_err();
        assert!(e.contains(want), "{e}\n want {want}");
    }
    let bad = fam("").replace(r#""layout": "crossing""#, r#""layout": "ring""#);
    let e = parse(&bad).unwrap_err();
    assert!(
        e.contains("generated[0].layout: unknown variant `ring`"),
        "{e}"
    );
}
