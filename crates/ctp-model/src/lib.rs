//! # ctp-model
//!
//! The cooperative trajectory planning model of `MODEL.md`.

pub mod scenario;
pub mod solution;
