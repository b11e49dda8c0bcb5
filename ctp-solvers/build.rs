//! Links Ipopt when the `ipopt` feature is on.
//!
//! Only `libipopt` is named: `pkg-config --libs ipopt` would add `-llapack
//! -lblas`, whose development symlinks Debian's coinor-libipopt-dev does not
//! install, while `libipopt.so` already depends on them (see
//! /work/shared/STACK.md).

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=CARGO_FEATURE_IPOPT");
    if std::env::var_os("CARGO_FEATURE_IPOPT").is_some() {
        println!("cargo:rustc-link-lib=dylib=ipopt");
    }
}
