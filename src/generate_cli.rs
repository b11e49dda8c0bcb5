//! `ctp generate`: a generated scenario ([`ctp::generate`]).

use super::Fail;
use ctp::CtpError;

/// The options of `ctp generate`.
#[derive(clap::Args)]
pub struct GenerateArgs {
    /// Number of vehicles.
    #[arg(long)]
    vehicles: usize,
    /// PRNG seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// `lanes` (one lane per aircraft) or `crossing` (targets
    /// clustered in reversed order: every path crosses every other).
    #[arg(long, default_value = "lanes")]
    layout: ctp::generate::Layout,
    /// `simultaneous` or `sequence` (shortest path first, at least 10 s
    /// apart).
    #[arg(long, default_value = "simultaneous")]
    arrival: ctp::generate::Arrival,
    /// Output file (default: standard output).
    #[arg(long)]
    out: Option<String>,
}

/// `ctp generate`.
pub fn run(a: GenerateArgs) -> Result<(), Fail> {
    let GenerateArgs {
        vehicles,
        seed,
        layout,
        arrival,
        out,
    } = a;
    let json = ctp::generate::generate_json_with(&ctp::generate::Generate {
        vehicles,
        seed,
        layout,
        arrival,
    })?;
    match out {
        Some(path) => {
            std::fs::write(&path, json).map_err(|source| CtpError::Io {
                path: path.clone(),
                source,
            })?;
            println!("scenario written to {path}");
        }
        None => print!("{json}"),
    }
    Ok(())
}
