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

/// A backend that ignores the evaluation budget (the SQP with the budget
/// taken out of its settings) runs behind `budget::Enforced` once
/// registered: it stops at the budget with not one evaluation past it.
#[test]
fn a_backend_that_ignores_the_budget_is_stopped_from_outside() {
    use ctp_solvers::{EvalBudget, Settings, Status};
    struct Deaf;
    impl ctp_solvers::Solver for Deaf {
        fn name(&self) -> &'static str {
            "deaf"
        }
        fn solve(
            &self,
            nlp: &dyn ctp_autodiff::Nlp,
            s: &Settings,
            w: Option<&ctp_solvers::WarmStart>,
        ) -> Result<ctp_solvers::Outcome, ctp_solvers::SolverError> {
            let s = s.clone().with_budget(EvalBudget::default());
            let mut out = Registry::builtin().get("sqp")?.solve(nlp, &s, w)?;
            out.solver = "deaf".into();
            Ok(out)
        }
    }
    let mut reg = Registry::empty();
    reg.register(Box::new(Deaf)).unwrap();
    let deaf = reg.get("deaf").unwrap();
    ctp_solvers::suite::run_check(&*deaf, "evaluation_limit", &Settings::default()).unwrap();
    let p = ctp_solvers::suite::problem("hs071").unwrap();
    let budget = EvalBudget {
        jacobian: Some(3),
        ..EvalBudget::default()
    };
    let out = deaf
        .solve(&p.problem, &Settings::default().with_budget(budget), None)
        .unwrap();
    assert_eq!(out.status, Status::EvaluationLimit, "{}", out.message);
    assert_eq!(out.stats.jacobian, 3);
    assert!(out.counters["budget_refused"] >= 1);
    assert!(
        out.message.contains("jacobian evaluations 3 of 3"),
        "{}",
        out.message
    );
    // unlimited: the backend's own outcome, untouched
    let free = deaf.solve(&p.problem, &Settings::default(), None).unwrap();
    assert_eq!(free.status, Status::Converged);
    assert!(!free.counters.contains_key("budget_refused"));
}
