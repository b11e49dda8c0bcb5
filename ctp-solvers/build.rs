//! Links Ipopt when the `ipopt` feature is on.
//!
//! Only `libipopt` is named: `pkg-config --libs ipopt` would add `-llapack
//! -lblas`, whose development symlinks Debian's coinor-libipopt-dev does not
//! install, while `libipopt.so` already depends on them (see
//! /work/shared/STACK.md).
//!
//! SCOTCH, which Debian's MUMPS orders with, is linked too when it is found,
//! for one call: `SCOTCH_randomReset` before each solve (src/ipopt.rs). A
//! direct link (rather than a `dlsym` in the process) also finds it when the
//! library is loaded with `RTLD_LOCAL`, as Python loads extension modules.
//! `CTP_SCOTCH_LIB` names the library (`scotch-7.0` for
//! `libscotch-7.0.so`); otherwise the usual library directories are searched
//! for `libscotch.so` or `libscotch-<version>.so`. Without SCOTCH, MUMPS has
//! no random ordering to reset, and the build says so.

use std::path::Path;

const LIB_DIRS: &[&str] = &[
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/lib/x86_64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
];

/// The link name of SCOTCH's library in `dir`: `scotch` for `libscotch.so`,
/// else the highest `scotch-<version>` (names sorted).
fn scotch_in(dir: &Path) -> Option<String> {
    if dir.join("libscotch.so").exists() {
        return Some("scotch".into());
    }
    let mut found: Vec<String> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|f| {
            let v = f.strip_prefix("libscotch-")?.strip_suffix(".so")?;
            (!v.is_empty() && v.chars().all(|c| c.is_ascii_digit() || c == '.'))
                .then(|| format!("scotch-{v}"))
        })
        .collect();
    found.sort();
    found.pop()
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=CARGO_FEATURE_IPOPT");
    println!("cargo:rerun-if-env-changed=CTP_SCOTCH_LIB");
    println!("cargo::rustc-check-cfg=cfg(ctp_scotch)");
    if std::env::var_os("CARGO_FEATURE_IPOPT").is_none() {
        return;
    }
    println!("cargo:rustc-link-lib=dylib=ipopt");
    let scotch = std::env::var("CTP_SCOTCH_LIB")
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| LIB_DIRS.iter().find_map(|d| scotch_in(Path::new(d))));
    match scotch {
        Some(lib) => {
            println!("cargo:rustc-link-lib=dylib={lib}");
            println!("cargo:rustc-cfg=ctp_scotch");
        }
        None => println!(
            "cargo:warning=SCOTCH not found (set CTP_SCOTCH_LIB): if this Ipopt's MUMPS orders with SCOTCH, a solve's result can depend on the solves before it in the process"
        ),
    }
}
