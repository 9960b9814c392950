//! Unit tests of the safeguard's constant data and rows.

use super::*;
use crate::paper::PositionSetup;
use crate::CcmpcSettings;

fn paper_model() -> SafeguardModel {
    let setup = PositionSetup::paper_prediction().unwrap();
    let ctrl = setup
        .controller(CcmpcSettings::default().with_safeguard(Safeguard::Recursive, 0.0))
        .unwrap();
    ctrl.safeguard_model().unwrap().clone()
}

#[test]
fn print_numbers() {
    let sg = paper_model();
    eprintln!("K = {}", sg.K);
    eprintln!("P_pos = {:?}, sigma_bar = {}", sg.P_pos, sg.sigma_bar);
    eprintln!("sigma_u = {}", sg.sigma_u);
    eprintln!("N: {:?}", sg.N.shape());
}
