//! The bad-input catalogue (`tests/bad_inputs/catalogue.json`, written by
//! `tests/bad_inputs/make_catalogue.py`): every case runs through the `ctp`
//! binary and must end with its exit code and message fragment, never a
//! panic; bad input (exit 2) is a one-line message within well under a
//! second, before anything is solved. A few unmutated controls (exit 0)
//! show that the checks reject only what is wrong.

use rand::RngExt;
use serde_json::Value;
use std::time::{Duration, Instant};

mod common;
use common::ctp;

const DIR: &str = "tests/bad_inputs";

fn catalogue() -> Vec<Value> {
    let text = std::fs::read_to_string(format!(
        "{}/{DIR}/catalogue.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("catalogue.json");
    serde_json::from_str(&text).expect("catalogue parses")
}

#[test]
fn catalogue_has_at_least_40_files_and_each_exists() {
    let cat = catalogue();
    let files: Vec<&str> = cat.iter().filter_map(|c| c["file"].as_str()).collect();
    assert!(files.len() >= 40, "{} files", files.len());
    assert!(files.iter().any(|f| f.starts_with("s_")));
    assert!(files.iter().filter(|f| f.starts_with("sol_")).count() >= 15);
    for f in files {
        let p = format!("{}/{DIR}/{f}", env!("CARGO_MANIFEST_DIR"));
        assert!(std::path::Path::new(&p).exists(), "{p}");
    }
}

#[test]
fn every_bad_input_ends_with_its_exit_code_and_message() {
    let tmp = common::tmp("plots");
    let mut failures = Vec::new();
    let mut ran = 0;
    for case in catalogue() {
        if case["needs"].as_str() == Some("ipopt") && !cfg!(feature = "ipopt") {
            continue;
        }
        let file = case["file"].as_str().map(|f| format!("{DIR}/{f}"));
        let args: Vec<String> = case["args"]
            .as_array()
            .expect("args")
            .iter()
            .map(|a| {
                let a = a.as_str().expect("string argument");
                let a = match &file {
                    Some(f) => a.replace("{file}", f),
                    None => a.to_string(),
                };
                a.replace("{tmp}", tmp.to_str().unwrap())
            })
            .collect();
        let expected = case["exit"].as_i64().expect("exit");
        let fragment = case["message"].as_str().expect("message");
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let t = Instant::now();
        let o = ctp(&argv);
        let elapsed = t.elapsed();
        ran += 1;
        let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
        let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
        let text = format!("{stdout}{stderr}");
        let mut why = Vec::new();
        if o.status.code() != Some(expected as i32) {
            why.push(format!("exit {:?}, expected {expected}", o.status.code()));
        }
        let searched = if expected == 0 { &text } else { &stderr };
        if !searched.contains(fragment) {
            why.push(format!("no {fragment:?} in the output"));
        }
        if text.contains("panicked") {
            why.push("panicked".into());
        }
        if expected == 2 {
            if stderr.trim().lines().count() != 1 {
                why.push("not a one-line error".into());
            }
            if elapsed > Duration::from_secs(2) {
                why.push(format!("took {elapsed:?}"));
            }
        }
        if !why.is_empty() {
            failures.push(format!(
                "ctp {}: {}\n    stderr: {}",
                args.join(" "),
                why.join("; "),
                stderr.trim()
            ));
        }
    }
    assert!(ran >= 60, "{ran} cases ran");
    assert!(
        failures.is_empty(),
        "{} of {ran} cases:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Every leaf path of a JSON value.
fn leaves(v: &Value, prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Object(m) => m.iter().for_each(|(k, c)| {
            prefix.push(k.clone());
            leaves(c, prefix, out);
            prefix.pop();
        }),
        Value::Array(a) => a.iter().enumerate().for_each(|(i, c)| {
            prefix.push(i.to_string());
            leaves(c, prefix, out);
            prefix.pop();
        }),
        _ => out.push(prefix.clone()),
    }
}

fn leaf<'a>(v: &'a mut Value, path: &[String]) -> &'a mut Value {
    path.iter().fold(v, |cur, p| match cur {
        Value::Array(a) => &mut a[p.parse::<usize>().unwrap()],
        other => &mut other[p.as_str()],
    })
}

/// The same files through the binary, mutated at random leaves: a scenario
/// checked against the base solution, and the base solution checked against
/// scenario 1. Exit 0, 1 or 2 and never a panic (exit 101) or a signal;
/// exit 2 is one line.
#[test]
fn mutated_files_through_the_binary_never_panic() {
    let root = env!("CARGO_MANIFEST_DIR");
    let scenario: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/scenarios/scenario1.json")).unwrap(),
    )
    .unwrap();
    let solution: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/{DIR}/base_solution.json")).unwrap(),
    )
    .unwrap();
    let values = [
        serde_json::json!(0),
        serde_json::json!(-1),
        serde_json::json!(1e-300),
        serde_json::json!(1e300),
        serde_json::json!(1u64 << 40),
        serde_json::json!(0.5),
        serde_json::json!(1e6),
        serde_json::json!("x"),
        Value::Null,
        serde_json::json!([]),
    ];
    let dir = common::tmp("mutated");
    let mut rng = <rand::rngs::Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(12);
    let mut codes = [0usize; 3];
    for case in 0..60 {
        let (mut v, is_solution) = if case % 2 == 0 {
            (scenario.clone(), false)
        } else {
            (solution.clone(), true)
        };
        let mut all = Vec::new();
        leaves(&v, &mut Vec::new(), &mut all);
        for _ in 0..=rng.random_range(0..3) {
            let path = &all[rng.random_range(0..all.len())];
            *leaf(&mut v, path) = values[rng.random_range(0..values.len())].clone();
        }
        let file = dir.join(format!("m{case}.json"));
        std::fs::write(&file, v.to_string()).unwrap();
        let f = file.to_str().unwrap();
        let base = format!("{DIR}/base_solution.json");
        let args: Vec<&str> = if is_solution {
            vec!["check", "scenarios/scenario1.json", f]
        } else {
            vec!["check", f, &base]
        };
        let o = ctp(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        assert!(
            matches!(code, Some(0..=2)),
            "ctp {}: exit {code:?}\n{stderr}",
            args.join(" ")
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        if code == Some(2) {
            assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        }
        codes[code.unwrap() as usize] += 1;
    }
    eprintln!("exit codes 0, 1, 2: {codes:?}");
    // most mutations are caught as bad input; some leave a checkable file
    assert!(codes[2] > 20, "{codes:?}");
}
