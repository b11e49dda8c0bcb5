//! The bad-input catalogue (`tests/bad_inputs/catalogue.json`, written by
//! `tests/bad_inputs/make_catalogue.py`): every case runs through the `ctp`
//! binary and must end with its exit code and message fragment, never a
//! panic; bad input (exit 2) is a one-line message within well under a
//! second, before anything is solved. A few unmutated controls (exit 0)
//! show that the checks reject only what is wrong.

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
    let tmp = common::tmp("bad", "plots");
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
