//! The external backends (adapter crates under `backends/`) in the `ctp`
//! binary: known by name with or without their cargo features, and side by
//! side with the built-in ones in `ctp compare`.

mod common;
use common::ctp;

#[test]
fn external_backends_are_known_by_name() {
    let r = ctp::registry();
    for name in ["open", "slsqp", "auglag"] {
        assert!(r.known().contains(&name), "{name}: {:?}", r.known());
    }
    #[cfg(not(feature = "open"))]
    {
        let e = r.get("open").err().unwrap().to_string();
        assert!(e.contains("--features open"), "{e}");
        let o = ctp(&["solve", "scenarios/scenario1.json", "--solver", "open"]);
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains("--features open"));
    }
    #[cfg(feature = "open")]
    assert_eq!(r.get("open").unwrap().name(), "open");
    #[cfg(feature = "slsqp")]
    assert_eq!(r.get("slsqp").unwrap().name(), "slsqp");
    #[cfg(feature = "auglag")]
    assert_eq!(r.get("auglag").unwrap().name(), "auglag");
}

/// `ctp compare --solvers sqp,ipopt,alm,open,slsqp` on a small generated
/// case (one aircraft, N_c = 10, m = 8): one row per backend, each with its
/// status and evaluation counts; the built-in SQP's run is verified. (Each
/// backend's solve of scenario 1 is a test of its own: tests/scenarios.rs
/// for the built-in ones, the adapter crates' tests for the external ones;
/// this test is about the comparison.)
#[cfg(all(feature = "ipopt", feature = "open", feature = "slsqp"))]
#[test]
fn compare_five_backends_side_by_side() {
    let d = common::tmp("compare");
    let g = common::ctp(&["generate", "--vehicles", "1", "--seed", "3"]);
    assert!(g.status.success(), "{}", common::text(&g));
    let mut v: serde_json::Value = serde_json::from_slice(&g.stdout).unwrap();
    v["discretization"]["collocation_intervals"] = 10.into();
    v["discretization"]["control_points"] = 8.into();
    v["discretization"]["multiresolution"] = serde_json::json!([10]);
    let sc = d.join("g.json");
    std::fs::write(&sc, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let rep = d.join("report");
    let o = ctp(&[
        "compare",
        sc.to_str().unwrap(),
        "--solvers",
        "sqp,ipopt,alm,open,slsqp",
        // OpEn's PANOC stops at the limit here: its row says so
        "--time-limit",
        "5",
        "--out",
        rep.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    // 0: all solved; 1: some backend did not (said in the report)
    assert!(matches!(o.status.code(), Some(0) | Some(1)), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let md = String::from_utf8_lossy(&o.stdout);
    println!("{md}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.with_extension("json")).unwrap())
            .unwrap();
    let rows = v["rows"].as_array().unwrap();
    let solvers: Vec<&str> = rows.iter().map(|r| r["solver"].as_str().unwrap()).collect();
    assert_eq!(solvers, ["sqp", "ipopt", "alm", "open", "slsqp"]);
    for r in rows {
        assert!(r["status"].is_string(), "{r}");
        assert!(md.contains(r["solver"].as_str().unwrap()));
    }
    assert_eq!(rows[0]["status"], "converged");
    assert_eq!(rows[0]["check_holds"], true);
}
