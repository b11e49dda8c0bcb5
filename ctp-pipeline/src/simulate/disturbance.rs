//! The disturbances of the closed-loop simulation: a constant wind, gusts
//! and control noise, each optional, seeded.
//!
//! * **Wind**: a constant horizontal wind of `speed` m/s blowing towards
//!   `heading_deg` (from +x towards +y, the scenario's heading convention).
//! * **Gusts**: on each axis (x, y, h) an independent first-order
//!   Gauss-Markov process of standard deviation `sigma` (m/s) and
//!   correlation time `length / v` (v the aircraft's airspeed): the
//!   longitudinal Dryden spectrum `Phi(w) = sigma^2 (2 L / (pi v)) / (1 +
//!   (L w / v)^2)` (MIL-F-8785C), used here on all three axes. The exact
//!   discrete update over a step `dt` is `g' = a g + sigma sqrt(1 - a^2) xi`
//!   with `a = exp(-v dt / L)`, `xi` standard normal; the process starts
//!   stationary (`g ~ N(0, sigma^2)`).
//! * **Control noise**: additive first-order Gauss-Markov noise on the
//!   applied `n_x`, `n_h` and bank angle `mu` (standard deviations `n_x`,
//!   `n_h` in g and `mu_deg`, time constant `tau` s), with `n_x` and `n_h`
//!   saturating at Table 1's limits (an actuator cannot exceed them).
//!
//! Wind and gusts add to the ground velocity (the states v, gamma, psi are
//! air-relative); gusts and noise are held over an integration step. Each
//! aircraft and each process draws from its own xoshiro256++ stream
//! (`rand`), seeded from the simulation's seed, the aircraft's index and
//! the process, so the same seed gives the same flight bit for bit and
//! adding a process does not change the draws of the others. Normal
//! deviates come from the Box-Muller transform.
//!
//! The compact form (`--disturbance`): components separated by `;`, each
//! `NAME:KEY=VALUE,...`, e.g. `wind:speed=5,heading=90;gust:sigma=3,L=300;
//! noise:nx=0.01,nh=0.02,mu=0.5,tau=1`, or `none`. The JSON form is
//! [`Disturbance`] (`{"wind": {"speed": 5, "heading_deg": 90}, "gust":
//! {"sigma": 3, "length": 300}, "noise": {"n_x": 0.01, "n_h": 0.02,
//! "mu_deg": 0.5, "tau": 1}}`).

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// Default time constant of the control noise, s.
pub const NOISE_TAU_S: f64 = 1.0;

/// A constant horizontal wind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// m/s.
    pub speed: f64,
    /// The direction the wind blows towards, degrees from +x towards +y.
    pub heading_deg: f64,
}

/// Gusts: a first-order Gauss-Markov (Dryden longitudinal) process per axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gust {
    /// Standard deviation per axis, m/s.
    pub sigma: f64,
    /// Correlation length L, m.
    pub length: f64,
}

/// Control noise: first-order Gauss-Markov processes on n_x, n_h and mu.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    /// Standard deviation of n_x, g.
    #[serde(default)]
    pub n_x: f64,
    /// Standard deviation of n_h, g.
    #[serde(default)]
    pub n_h: f64,
    /// Standard deviation of the bank angle, degrees.
    #[serde(default)]
    pub mu_deg: f64,
    /// Time constant, s.
    #[serde(default = "noise_tau")]
    pub tau: f64,
}

fn noise_tau() -> f64 {
    NOISE_TAU_S
}

/// The disturbance of a simulation (every part optional; none: a flight
/// in still air with exact controls).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// Constant wind.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind: Option<Wind>,
    /// Gusts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gust: Option<Gust>,
    /// Control noise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<Noise>,
}

fn number(comp: &str, key: &str, v: &str) -> Result<f64, String> {
    v.trim()
        .parse::<f64>()
        .map_err(|_| format!("{comp}:{key}={v}: not a number"))
}

impl Disturbance {
    /// Parse the compact form (`gust:sigma=3,L=300;wind:speed=5,heading=90`),
    /// the JSON form (text starting with `{`), or `none`; then
    /// [`Disturbance::validate`].
    pub fn parse(spec: &str) -> Result<Disturbance, String> {
        let s = spec.trim();
        let d = if s.starts_with('{') {
            serde_json::from_str(s).map_err(|e| format!("not a disturbance: {e}"))?
        } else if s.is_empty() || s == "none" {
            Disturbance::default()
        } else {
            Self::parse_compact(s)?
        };
        d.validate()?;
        Ok(d)
    }

    fn parse_compact(s: &str) -> Result<Disturbance, String> {
        let mut d = Disturbance::default();
        for part in s.split(';').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, rest) = part.split_once(':').unwrap_or((part, ""));
            let mut kv = Vec::new();
            for item in rest.split(',').map(str::trim).filter(|p| !p.is_empty()) {
                let (k, v) = item
                    .split_once('=')
                    .ok_or_else(|| format!("{name}: `{item}` is not KEY=VALUE"))?;
                kv.push((k.trim().to_string(), number(name, k.trim(), v)?));
            }
            let get = |keys: &[&str], known: &str| -> Result<Vec<Option<f64>>, String> {
                if let Some((k, _)) = kv.iter().find(|(k, _)| !keys.contains(&k.as_str())) {
                    return Err(format!("{name}: unknown key `{k}` (known: {known})"));
                }
                Ok(keys
                    .iter()
                    .map(|k| kv.iter().find(|(q, _)| q == k).map(|(_, v)| *v))
                    .collect())
            };
            let required =
                |v: Option<f64>, k: &str| v.ok_or_else(|| format!("{name}: `{k}` is missing"));
            match name {
                "wind" => {
                    let v = get(&["speed", "heading"], "speed, heading")?;
                    d.wind = Some(Wind {
                        speed: required(v[0], "speed")?,
                        heading_deg: required(v[1], "heading")?,
                    });
                }
                "gust" => {
                    let v = get(&["sigma", "L"], "sigma, L")?;
                    d.gust = Some(Gust {
                        sigma: required(v[0], "sigma")?,
                        length: required(v[1], "L")?,
                    });
                }
                "noise" => {
                    let v = get(&["nx", "nh", "mu", "tau"], "nx, nh, mu, tau")?;
                    d.noise = Some(Noise {
                        n_x: v[0].unwrap_or(0.0),
                        n_h: v[1].unwrap_or(0.0),
                        mu_deg: v[2].unwrap_or(0.0),
                        tau: v[3].unwrap_or(NOISE_TAU_S),
                    });
                }
                other => {
                    return Err(format!(
                        "unknown disturbance `{other}` (known: wind, gust, noise; or none)"
                    ))
                }
            }
        }
        Ok(d)
    }

    /// Every number finite; speeds and deviations >= 0, lengths and time
    /// constants > 0.
    pub fn validate(&self) -> Result<(), String> {
        let nonneg = |what: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(format!("{what} = {x}: must be a finite number >= 0"))
            }
        };
        let positive = |what: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(format!("{what} = {x}: must be a finite number > 0"))
            }
        };
        if let Some(w) = &self.wind {
            nonneg("wind speed", w.speed)?;
            if !w.heading_deg.is_finite() {
                return Err(format!("wind heading = {}: must be finite", w.heading_deg));
            }
        }
        if let Some(g) = &self.gust {
            nonneg("gust sigma", g.sigma)?;
            positive("gust L", g.length)?;
        }
        if let Some(n) = &self.noise {
            nonneg("noise nx", n.n_x)?;
            nonneg("noise nh", n.n_h)?;
            nonneg("noise mu", n.mu_deg)?;
            positive("noise tau", n.tau)?;
        }
        Ok(())
    }

    /// The compact form (what [`Disturbance::parse`] reads back).
    pub fn label(&self) -> String {
        let mut parts = Vec::new();
        if let Some(w) = &self.wind {
            parts.push(format!("wind:speed={},heading={}", w.speed, w.heading_deg));
        }
        if let Some(g) = &self.gust {
            parts.push(format!("gust:sigma={},L={}", g.sigma, g.length));
        }
        if let Some(n) = &self.noise {
            parts.push(format!(
                "noise:nx={},nh={},mu={},tau={}",
                n.n_x, n.n_h, n.mu_deg, n.tau
            ));
        }
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(";")
        }
    }

    /// The constant wind vector, m/s.
    pub fn wind_vector(&self) -> [f64; 3] {
        self.wind.as_ref().map_or([0.0; 3], |w| {
            let a = w.heading_deg.to_radians();
            [w.speed * a.cos(), w.speed * a.sin(), 0.0]
        })
    }
}

/// A standard normal deviate (Box-Muller, the cosine branch).
fn normal(r: &mut Xoshiro256PlusPlus) -> f64 {
    let u1: f64 = 1.0 - r.random::<f64>(); // (0, 1]
    let u2: f64 = r.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The stream of aircraft `j`, process `p` (0 gusts, 1 noise).
fn stream(seed: u64, j: usize, p: u64) -> Xoshiro256PlusPlus {
    let k = (j as u64).wrapping_mul(2).wrapping_add(p).wrapping_add(1);
    Xoshiro256PlusPlus::seed_from_u64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// A vector first-order Gauss-Markov process with stationary standard
/// deviations `sigma`.
#[derive(Clone, Debug)]
struct Markov<const N: usize> {
    sigma: [f64; N],
    value: [f64; N],
    rng: Xoshiro256PlusPlus,
}

impl<const N: usize> Markov<N> {
    fn new(sigma: [f64; N], mut rng: Xoshiro256PlusPlus) -> Self {
        let value = std::array::from_fn(|i| sigma[i] * normal(&mut rng));
        Markov { sigma, value, rng }
    }
    /// Advance by a step whose correlation factor is `a = exp(-dt / T)`.
    fn step(&mut self, a: f64) {
        let b = (1.0 - a * a).max(0.0).sqrt();
        for i in 0..N {
            self.value[i] = a * self.value[i] + self.sigma[i] * b * normal(&mut self.rng);
        }
    }
}

/// The disturbance acting on one aircraft: its gust and noise states.
#[derive(Clone, Debug)]
pub struct AircraftDisturbance {
    wind: [f64; 3],
    gust: Option<(Markov<3>, f64)>,
    noise: Option<(Markov<3>, f64)>,
}

impl AircraftDisturbance {
    /// The processes of aircraft `j` under `d`, seeded by `seed`.
    pub fn new(d: &Disturbance, seed: u64, j: usize) -> Self {
        AircraftDisturbance {
            wind: d.wind_vector(),
            gust: d
                .gust
                .as_ref()
                .map(|g| (Markov::new([g.sigma; 3], stream(seed, j, 0)), g.length)),
            noise: d.noise.as_ref().map(|n| {
                let s = [n.n_x, n.n_h, n.mu_deg.to_radians()];
                (Markov::new(s, stream(seed, j, 1)), n.tau)
            }),
        }
    }
    /// The wind (constant + gust) during the coming step, m/s.
    pub fn wind(&self) -> [f64; 3] {
        let g = self.gust.as_ref().map_or([0.0; 3], |(m, _)| m.value);
        std::array::from_fn(|i| self.wind[i] + g[i])
    }
    /// The control noise (n_x, n_h, mu in rad) during the coming step.
    pub fn noise(&self) -> [f64; 3] {
        self.noise.as_ref().map_or([0.0; 3], |(m, _)| m.value)
    }
    /// Advance the processes over a step of `dt` s at airspeed `v`.
    pub fn advance(&mut self, dt: f64, v: f64) {
        if let Some((m, l)) = &mut self.gust {
            m.step((-v.abs() * dt / *l).exp());
        }
        if let Some((m, tau)) = &mut self.noise {
            m.step((-dt / *tau).exp());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compact_and_json_forms() {
        let d = Disturbance::parse("gust:sigma=3,L=300; wind:speed=5,heading=90").unwrap();
        assert_eq!(d.gust.as_ref().unwrap().sigma, 3.0);
        assert_eq!(d.wind.as_ref().unwrap().heading_deg, 90.0);
        assert_eq!(Disturbance::parse(&d.label()).unwrap(), d);
        let j = Disturbance::parse(r#"{"gust": {"sigma": 3, "length": 300}}"#).unwrap();
        assert_eq!(j.gust, d.gust);
        assert_eq!(Disturbance::parse("none").unwrap(), Disturbance::default());
        let n = Disturbance::parse("noise:nh=0.02").unwrap().noise.unwrap();
        assert_eq!((n.n_h, n.n_x, n.tau), (0.02, 0.0, NOISE_TAU_S));
    }

    #[test]
    fn bad_forms_say_what_is_wrong() {
        let e = |s: &str| Disturbance::parse(s).unwrap_err();
        assert!(e("gust:sigma=-1,L=300").contains("gust sigma = -1"));
        assert!(e("gust:sigma=1,Q=3").contains("unknown key `Q`"));
        assert!(e("gust:sigma=1").contains("`L` is missing"));
        assert!(e("storm:x=1").contains("unknown disturbance `storm`"));
        assert!(e("gust:sigma=abc,L=1").contains("not a number"));
        assert!(e("noise:tau=0").contains("noise tau"));
        assert!(e(r#"{"gusts": {}}"#).contains("unknown field"));
    }

    #[test]
    fn gusts_are_seeded_and_have_the_stated_variance() {
        let d = Disturbance::parse("gust:sigma=3,L=300").unwrap();
        let run = |seed| {
            let mut a = AircraftDisturbance::new(&d, seed, 0);
            let mut out = Vec::new();
            for _ in 0..20000 {
                out.push(a.wind()[0]);
                a.advance(0.5, 200.0);
            }
            out
        };
        let (x, y) = (run(7), run(7));
        assert_eq!(x, y);
        assert_ne!(x, run(8));
        let var = x.iter().map(|g| g * g).sum::<f64>() / x.len() as f64;
        assert!((var.sqrt() - 3.0).abs() < 0.15, "std {}", var.sqrt());
        // lag-one correlation exp(-v dt / L) = exp(-1/3)
        let c = x.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (x.len() - 1) as f64 / var;
        assert!((c - (-1.0f64 / 3.0).exp()).abs() < 0.03, "correlation {c}");
    }
}
