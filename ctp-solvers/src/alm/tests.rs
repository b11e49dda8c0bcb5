//! Unit tests of the ALM backend.

use super::*;

#[test]
fn the_option_tables_defaults_are_the_struct_defaults() {
    let mut s = Settings::default();
    for o in crate::options::ALM {
        s = s.with_option(o.name, o.default);
    }
    assert_eq!(Params::from_settings(&s).unwrap(), Params::default());
}
