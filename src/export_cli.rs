//! `ctp export`: the NLP of the final grid as an AMPL .nl file
//! ([`ctp_pipeline::export`], docs/export.md).

use super::{create_parent, load_scenario, Fail};
use ctp::pipeline::SolveOptions;
use ctp::CtpError;

/// The options of `ctp export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// Scenario JSON file.
    scenario: String,
    /// File format (only `nl`).
    #[arg(long, default_value = "nl")]
    format: String,
    /// Output file FILE.nl (FILE.row and FILE.col go beside it).
    #[arg(long)]
    out: String,
    /// Collocation intervals N_c (default: the scenario's).
    #[arg(long)]
    collocation: Option<usize>,
    /// Control points per vehicle m (default: the scenario's).
    #[arg(long = "control-points")]
    control_points: Option<usize>,
    /// Keep collision rows where aircraft come within d_safe + this many
    /// metres at the start (`inf`: every row).
    #[arg(long = "separation-margin", default_value_t = 3000.0)]
    separation_margin: f64,
    /// How branches are written: `if` (AMPL's if-then-else, o35) or
    /// `products` (comparisons times branches, for readers without o35
    /// such as CasADi's NlpBuilder).
    #[arg(long, default_value = "if")]
    branches: String,
}

/// `ctp export`.
pub fn run(a: ExportArgs) -> Result<(), Fail> {
    let ExportArgs {
        scenario,
        format,
        out,
        collocation,
        control_points,
        separation_margin,
        branches,
    } = a;
    use ctp_autodiff::nl::{Branches, NlOptions};
    if format != "nl" {
        return Err(Fail::Input(CtpError::Usage(format!(
            "--format: unknown format `{format}` (nl)"
        ))));
    }
    let branches = match branches.as_str() {
        "if" => Branches::IfThenElse,
        "products" => Branches::Products,
        b => {
            return Err(Fail::Input(CtpError::Usage(format!(
                "--branches: unknown value `{b}` (if or products)"
            ))))
        }
    };
    let sc = load_scenario(&scenario)?;
    let opts = SolveOptions {
        collocation,
        control_points,
        multiresolution: false,
        refine: false,
        separation_margin,
        registry: ctp::registry(),
        ..SolveOptions::default()
    };
    let nl = NlOptions {
        branches,
        name: sc.name.clone(),
    };
    let ex = ctp_pipeline::export::export_nl(&sc, &opts, &nl, &mut |l| eprintln!("== {l}"))?;
    create_parent(&out)?;
    let paths = ctp_pipeline::export::write_files(&ex.files, std::path::Path::new(&out))?;
    let st = &ex.files.stats;
    println!(
        "{}: {} variables, {} rows ({} nonlinear), {} Jacobian and {} gradient nonzeros, {} defined variables, {} branches",
        sc.name,
        st.vars,
        st.rows,
        st.nonlinear_rows,
        st.jacobian_nonzeros,
        st.gradient_nonzeros,
        st.defined,
        st.branches
    );
    println!(
        "objective at the start {:.12e}; recorded rows agree with ctp's to {:.1e} (relative) there",
        ctp_autodiff::Nlp::objective(&ex.problem, ctp_autodiff::Nlp::initial_point(&ex.problem)),
        ex.recorded.value_gap
    );
    for p in &paths {
        println!("written {}", p.display());
    }
    Ok(())
}
