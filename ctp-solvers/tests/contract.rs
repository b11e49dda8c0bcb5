//! The backend contract ([`ctp_solvers::suite::contract`]) over every
//! backend of the built-in registry: the shared problem suite,
//! determinism, limits, NaN handling and settings checks. An external
//! adapter's tests call the same function.

use ctp_solvers::suite::{contract, Exemption};
use ctp_solvers::Registry;

fn holds(name: &str) {
    let reg = Registry::builtin();
    let solver = reg.get(name).expect("built-in backend");
    let rep = contract(&*solver, &[]);
    println!(
        "{name}: passed {} ({}), exempted {:?}",
        rep.passed.len(),
        rep.passed.join(", "),
        rep.exempted
    );
    rep.assert_ok();
}

#[test]
fn sqp() {
    holds("sqp");
}

#[cfg(feature = "ipopt")]
#[test]
fn ipopt() {
    holds("ipopt");
}

#[test]
fn alm() {
    holds("alm");
}

#[test]
fn every_registered_backend_is_covered() {
    let mut covered = vec!["sqp", "alm"];
    if cfg!(feature = "ipopt") {
        covered.push("ipopt");
    }
    for n in Registry::builtin().names() {
        assert!(covered.contains(&n), "backend `{n}` has no contract test");
    }
}

/// A backend that cannot do something says so; a wrong exemption is
/// itself a failure, an exempted check that fails does not fail the
/// contract.
#[test]
fn exemptions_are_named_and_checked() {
    /// Returns the start as the solution: passes nothing by its "algorithm".
    struct Lazy;
    impl ctp_solvers::Solver for Lazy {
        fn name(&self) -> &'static str {
            "lazy"
        }
        fn solve(
            &self,
            nlp: &dyn ctp_autodiff::Nlp,
            s: &ctp_solvers::Settings,
            _: Option<&ctp_solvers::WarmStart>,
        ) -> Result<ctp_solvers::Outcome, ctp_solvers::SolverError> {
            let sqp = Registry::builtin().get("sqp")?;
            let mut out = sqp.solve(nlp, &s.clone().with_max_iterations(1), None)?;
            out.solver = "lazy".into();
            Ok(out)
        }
    }
    let rep = contract(&Lazy, &[]);
    assert!(!rep.ok());
    assert!(
        rep.failures.iter().any(|f| f.starts_with("hs071: ")),
        "{:?}",
        rep.failures
    );
    let ex = [
        Exemption {
            item: "hs071",
            reason: "one iteration only",
        },
        Exemption {
            item: "hs999",
            reason: "typo",
        },
    ];
    let rep = contract(&Lazy, &ex);
    assert!(rep
        .failures
        .iter()
        .any(|f| f.contains("exemption of `hs999`")));
    assert!(!rep.failures.iter().any(|f| f.starts_with("hs071: ")));
    assert!(rep
        .exempted
        .iter()
        .any(|(i, r, _)| i == "hs071" && r == "one iteration only"));
}
