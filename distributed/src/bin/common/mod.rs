//! What both binaries share: reading their command lines and their
//! scenario.

use ccmpc::experiment::Scenario;
use ccmpc_distributed::Error;

/// The value `v` of the flag `flag`, parsed; else an error saying what was
/// `expected`.
pub fn parse<T: std::str::FromStr>(flag: &str, v: &str, expected: &str) -> Result<T, Error> {
    v.parse()
        .map_err(|_| Error::Other(format!("{flag} {v}: expected {expected}")))
}

/// The outer steps of a run of the scenario `s`.
pub fn outer_steps(s: &Scenario) -> usize {
    (s.timing.duration / s.timing.T_out).round() as usize
}
