//! `ctp suite`: each run of a suite in a fresh child process of this
//! binary (`ctp suite --run-json RUN`), with a wall-clock allowance.

use crate::suite::{Record, Run};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Wall-clock allowance of a child: `1.5 * time_limit_s + 10` s (the time
/// limit applies to each NLP solve; the pipeline has a few).
pub fn allowance(run: &Run) -> Duration {
    Duration::from_secs_f64(1.5 * run.settings.time_limit_s + 10.0)
}

/// A private copy of the running binary in a fresh temporary directory
/// (in a shared tree `target/release/ctp` can be rebuilt mid-suite); the
/// directory is removed on drop.
pub struct ChildExe {
    dir: Option<PathBuf>,
    /// The binary to run.
    pub path: PathBuf,
}

impl ChildExe {
    /// Copy `/proc/self/exe` (else the current exe path is used as is).
    pub fn new() -> Self {
        let dir = std::env::temp_dir().join(format!("ctp-suite-{}", std::process::id()));
        let copy = dir.join("ctp");
        let src = if Path::new("/proc/self/exe").exists() {
            PathBuf::from("/proc/self/exe")
        } else {
            std::env::current_exe().unwrap_or_else(|_| "ctp".into())
        };
        match std::fs::create_dir_all(&dir).and_then(|_| std::fs::copy(&src, &copy)) {
            Ok(_) => ChildExe {
                dir: Some(dir),
                path: copy,
            },
            Err(_) => ChildExe {
                dir: None,
                path: std::env::current_exe().unwrap_or_else(|_| "ctp".into()),
            },
        }
    }
}

impl Default for ChildExe {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for ChildExe {
    fn drop(&mut self) {
        if let Some(d) = &self.dir {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// Run one run in a child process of `exe`: single-threaded (the BLAS and
/// OpenMP thread counts are set to 1), killed after [`allowance`]. A child
/// that dies or prints no record gives a `crashed` record, one that is
/// killed a `killed` record.
pub fn run_in_child(exe: &Path, run: &Run) -> Record {
    let json = serde_json::to_string(run).expect("runs serialize");
    let child = Command::new(exe)
        .args(["suite", "--run-json", &json])
        .env("OMP_NUM_THREADS", "1")
        .env("OPENBLAS_NUM_THREADS", "1")
        .env("RAYON_NUM_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => {
            return Record::failed(run, "crashed", format!("cannot run {}: {e}", exe.display()))
        }
    };
    let mut out_pipe = child.stdout.take().expect("piped");
    let mut err_pipe = child.stderr.take().expect("piped");
    let out_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out_pipe.read_to_string(&mut s);
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err_pipe.read_to_string(&mut s);
        s
    });
    let t0 = Instant::now();
    let limit = allowance(run);
    let mut killed = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if t0.elapsed() > limit => {
                let _ = child.kill();
                killed = true;
                break child.wait().ok();
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(_) => break None,
        }
    };
    let out = out_t.join().unwrap_or_default();
    let err = err_t.join().unwrap_or_default();
    if killed {
        let mut r = Record::failed(
            run,
            "killed",
            format!("still running after {:.0} s: killed", limit.as_secs_f64()),
        );
        r.solve_time_s = t0.elapsed().as_secs_f64();
        return r;
    }
    let line = out.lines().rev().find(|l| l.starts_with('{'));
    match line.map(serde_json::from_str::<Record>) {
        Some(Ok(rec)) => rec,
        _ => {
            let tail: String = err
                .trim()
                .chars()
                .rev()
                .take(300)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            Record::failed(
                run,
                "crashed",
                format!(
                    "child exited with {}: {}",
                    status.map_or("no status".into(), |s| s.to_string()),
                    tail.replace('\n', " ")
                ),
            )
        }
    }
}
