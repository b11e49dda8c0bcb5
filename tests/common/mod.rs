//! Helpers shared by the tests that run the `ctp` binary (each test file
//! includes this module with `mod common;`; not every file uses every
//! helper).
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Run the `ctp` binary of this build in the project folder.
pub fn ctp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctp"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run ctp")
}

/// A fresh temporary folder `ctp-{test file}-{pid}-{name}`.
pub fn tmp(name: &str) -> PathBuf {
    // the test binary is `{file}-{hash}`
    let exe = std::env::current_exe().expect("test binary path");
    let stem = exe.file_stem().and_then(|s| s.to_str()).unwrap_or("test");
    let file = stem.rsplit_once('-').map_or(stem, |(f, _)| f);
    let d = std::env::temp_dir().join(format!("ctp-{file}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A run's stdout and stderr, labelled, for assertions and their messages.
pub fn text(o: &Output) -> String {
    format!(
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
