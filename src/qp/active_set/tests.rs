//! Unit tests of the dual active-set back end.

use super::*;
use approx::assert_relative_eq;

fn qp(P: DMatrix<f64>, q: &[f64], G: DMatrix<f64>, h: &[f64]) -> DenseQp {
    DenseQp {
        P,
        q: DVector::from_row_slice(q),
        G,
        h: DVector::from_row_slice(h),
    }
}

#[test]
fn one_dimensional_bound_is_hit_with_the_hand_multiplier() {
    // min x² − 6x (P = 2, q = −6) s.t. x ≤ 1: x = 1, z = −(P x + q) = 4.
    let p = qp(
        DMatrix::from_element(1, 1, 2.0),
        &[-6.0],
        DMatrix::from_element(1, 1, 1.0),
        &[1.0],
    );
    let sol = ActiveSetBackend::default().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Solved);
    assert_relative_eq!(sol.x[0], 1.0, epsilon = 1e-14);
    assert_relative_eq!(sol.z[0], 4.0, epsilon = 1e-14);
    assert_relative_eq!(sol.objective, -5.0, epsilon = 1e-14);
}

#[test]
fn opposite_rows_with_negative_sum_are_infeasible() {
    // x ≤ −1 and −x ≤ −1: the second normal is −1 times the first.
    let p = qp(
        DMatrix::identity(1, 1),
        &[0.0],
        DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
        &[-1.0, -1.0],
    );
    let sol = ActiveSetBackend::default().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Infeasible);
}

#[test]
fn zero_rows_are_ignored_or_infeasible_by_the_sign_of_h() {
    let G = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 1.0, 0.0]);
    let ok = qp(
        DMatrix::identity(2, 2),
        &[-3.0, 0.0],
        G.clone(),
        &[0.0, 1.0],
    );
    let sol = ActiveSetBackend::default().solve(&ok).unwrap();
    assert_eq!(sol.status, QpStatus::Solved);
    assert_relative_eq!(sol.x[0], 1.0, epsilon = 1e-14);
    let bad = qp(DMatrix::identity(2, 2), &[-3.0, 0.0], G, &[-1e-3, 1.0]);
    let sol = ActiveSetBackend::default().solve(&bad).unwrap();
    assert_eq!(sol.status, QpStatus::Infeasible);
}

#[test]
fn iteration_cap_is_a_status() {
    let p = qp(
        DMatrix::identity(2, 2),
        &[-2.0, 3.0],
        DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0]),
        &[1.0; 4],
    );
    let settings = ActiveSetSettings::default().with_max_iterations(1);
    let sol = ActiveSetBackend::new(settings).unwrap().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::MaxIterations);
    assert_eq!(sol.iterations, 1);
}

#[test]
fn failed_final_check_is_a_numerical_error_not_solved() {
    // A stationarity tolerance below rounding (1e-300) cannot be met:
    // the answer must be reported as a numerical error.
    let p = qp(
        DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]),
        &[-2.0, 3.0],
        DMatrix::from_row_slice(2, 2, &[1.0, 0.7, -0.2, -1.0]),
        &[0.5, 0.3],
    );
    let settings = ActiveSetSettings::default().with_stationarity_tol(1e-300);
    let sol = ActiveSetBackend::new(settings).unwrap().solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::NumericalError);
}

#[test]
fn settings_out_of_range_are_rejected_by_name() {
    let err =
        ActiveSetBackend::new(ActiveSetSettings::default().with_dependence_tol(0.0)).unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid QP data: dependence_tol = 0 is outside (0, 1)"
    );
}

/// Every tolerance must lie in the open interval `(0, 1)`: both ends,
/// NaN and a negative value are refused by name; a value inside passes.
#[test]
fn every_tolerance_is_checked_against_the_open_unit_interval() {
    type Set = fn(ActiveSetSettings, f64) -> ActiveSetSettings;
    let setters: [(&str, Set); 3] = [
        ("feasibility_tol", ActiveSetSettings::with_feasibility_tol),
        ("dependence_tol", ActiveSetSettings::with_dependence_tol),
        ("stationarity_tol", ActiveSetSettings::with_stationarity_tol),
    ];
    for (name, set) in setters {
        for bad in [0.0, 1.0, -0.5, f64::NAN] {
            match set(ActiveSetSettings::default(), bad).validate() {
                Err(InputError::OutOfRange { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{name} = {bad}: {other:?}"),
            }
        }
        assert!(set(ActiveSetSettings::default(), 0.5).validate().is_ok());
    }
    let err = ActiveSetSettings::default()
        .with_max_iterations(0)
        .validate();
    assert!(matches!(err, Err(InputError::OutOfRange { name, .. }) if name == "max_iterations"));
}

/// Each builder sets its own field and no other, and the back end
/// reports the settings it was made with.
#[test]
fn builders_set_their_field_and_the_back_end_keeps_them() {
    let d = ActiveSetSettings::default();
    let s = d
        .clone()
        .with_feasibility_tol(1e-7)
        .with_dependence_tol(1e-11)
        .with_stationarity_tol(1e-5)
        .with_max_iterations(17)
        .with_warm_start(false);
    assert_ne!(
        (d.feasibility_tol, d.dependence_tol, d.stationarity_tol),
        (1e-7, 1e-11, 1e-5)
    );
    assert_eq!(
        (s.feasibility_tol, s.dependence_tol, s.stationarity_tol),
        (1e-7, 1e-11, 1e-5)
    );
    assert_eq!((s.max_iterations, s.warm_start), (17, false));
    assert_eq!(ActiveSetBackend::new(s.clone()).unwrap().settings(), &s);
}

#[test]
fn solve_with_needs_a_hessian() {
    let err = ActiveSetBackend::default()
        .solve_with(
            &DVector::zeros(1),
            &DMatrix::zeros(0, 1),
            &DVector::zeros(0),
        )
        .unwrap_err();
    assert!(matches!(err, QpError::Setup { .. }), "{err}");
}

/// `z = J_2 d_2`, the last `n − q` columns of `J` against the last `n − q`
/// entries of `d`, overwriting whatever `z` held; zero at `q = n`, where no
/// direction is left (by hand, `J = I`, after two `add`s on `n = 2`).
#[test]
fn the_primal_direction_is_j2_d2_and_zero_with_n_active() {
    let mut f = Factor::new(2);
    f.reset(&DMatrix::identity(2, 2));
    let d = DVector::from_vec(vec![3.0, -4.0]);
    let mut z = DVector::from_element(2, f64::NAN);
    f.primal_direction(&d, &mut z);
    assert_eq!(z.as_slice(), &[3.0, -4.0]); // q = 0: J d
    f.add(&mut DVector::from_vec(vec![1.0, 0.0]));
    z.fill(f64::NAN);
    f.primal_direction(&d, &mut z);
    assert_eq!(z.as_slice(), &[0.0, -4.0]); // q = 1: the second column only
    f.add(&mut DVector::from_vec(vec![0.0, 1.0]));
    assert_eq!(f.q, 2);
    z.fill(f64::NAN);
    f.primal_direction(&d, &mut z);
    assert_eq!(z.as_slice(), &[0.0, 0.0]);
}
