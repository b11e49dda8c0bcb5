//! Python bindings of `ctp`: the module `ctp`, built with maturin
//! (`maturin build --release -m ctp-python/Cargo.toml`).
//!
//! Everything lives behind the cargo feature `python` (which maturin turns
//! on through `pyproject.toml`). Without it this crate is an empty library,
//! so `cargo build --workspace` / `cargo test --workspace` need neither
//! Python nor pyo3.
//!
//! The Python API is documented in `python/README.md` and in the
//! docstrings (`help(ctp)`).

#[cfg(feature = "python")]
mod expr_py;
#[cfg(feature = "python")]
mod py;
#[cfg(feature = "python")]
mod replan_py;
#[cfg(feature = "python")]
mod result_py;
#[cfg(feature = "python")]
mod scenario_py;
#[cfg(feature = "python")]
mod settings_py;
#[cfg(feature = "python")]
mod solve_py;
#[cfg(feature = "python")]
mod suite;
