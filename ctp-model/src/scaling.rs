//! Scaling of variables and rows (MODEL.md: control points in km, T in
//! units of 100 s, rows in km, 100 m/s, rad, g).

/// Metres per scaled length unit (km).
pub const KM: f64 = 1000.0;
/// Seconds per scaled time unit.
pub const TIME: f64 = 100.0;
/// m/s per scaled speed unit.
pub const SPEED: f64 = 100.0;
