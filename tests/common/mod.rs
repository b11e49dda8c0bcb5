//! Helpers shared by the tests that run the `ctp` binary.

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

/// A fresh temporary folder `ctp-{suite}-{pid}-{name}`.
pub fn tmp(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctp-{suite}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}
