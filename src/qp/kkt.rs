//! KKT conditions of a [`DenseQp`], checked independently of the back ends.
//!
//! A pair `(x, z)` is optimal for the convex QP iff (Nocedal & Wright,
//! *Numerical Optimization*, 2nd ed., Thm. 16.4)
//!
//! $$ P x + q + G^\top z = 0, \quad G x \le h, \quad z \ge 0, \quad
//!    z\_i (h - G x)\_i = 0 . $$

use nalgebra::DVector;

use super::DenseQp;

/// Residuals of the four KKT conditions at `(x, z)`, each scaled so that
/// `1e-6` means "satisfied to a part in a million of the data's size".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KktReport {
    /// `‖P x + q + Gᵀ z‖_∞ / (1 + ‖q‖_∞ + ‖P x‖_∞ + ‖Gᵀ z‖_∞)`.
    pub stationarity: f64,
    /// `max(0, max_i (G x − h)_i) / (1 + ‖h‖_∞)`.
    pub primal_infeasibility: f64,
    /// `max(0, −min_i z_i) / (1 + ‖z‖_∞)`.
    pub dual_infeasibility: f64,
    /// `max_i |z_i (h − G x)_i| / (1 + |objective|)`.
    pub complementarity: f64,
}

impl KktReport {
    /// Largest of the four residuals.
    #[must_use]
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal_infeasibility)
            .max(self.dual_infeasibility)
            .max(self.complementarity)
    }
}

/// Evaluates the KKT residuals of `qp` at the primal–dual pair `(x, z)`.
///
/// # Panics
/// If `x` or `z` does not match the dimensions of `qp` (programmer misuse).
#[must_use]
pub fn kkt_residuals(qp: &DenseQp, x: &DVector<f64>, z: &DVector<f64>) -> KktReport {
    assert_eq!(x.len(), qp.n_vars(), "x has the wrong length");
    assert_eq!(z.len(), qp.n_constraints(), "z has the wrong length");
    let px = &qp.P * x;
    let gtz = qp.G.transpose() * z;
    let grad = &px + &qp.q + &gtz;
    let slack = &qp.h - &qp.G * x;
    let inf = |v: &DVector<f64>| v.amax();
    let stationarity = inf(&grad) / (1.0 + inf(&qp.q) + inf(&px) + inf(&gtz));
    let primal_infeasibility = slack.iter().fold(0.0_f64, |a, &s| a.max(-s)) / (1.0 + inf(&qp.h));
    let dual_infeasibility = z.iter().fold(0.0_f64, |a, &zi| a.max(-zi)) / (1.0 + inf(z));
    let complementarity = z
        .iter()
        .zip(slack.iter())
        .fold(0.0_f64, |a, (zi, si)| a.max((zi * si).abs()))
        / (1.0 + qp.objective(x).abs());
    KktReport {
        stationarity,
        primal_infeasibility,
        dual_infeasibility,
        complementarity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn hand_solved_qp_passes_and_a_perturbed_one_fails() {
        // min ½x² − 2x s.t. x ≤ 1: x* = 1, z* = 1 (by hand).
        let qp = DenseQp {
            P: DMatrix::identity(1, 1),
            q: DVector::from_vec(vec![-2.0]),
            G: DMatrix::identity(1, 1),
            h: DVector::from_vec(vec![1.0]),
        };
        let good = kkt_residuals(
            &qp,
            &DVector::from_vec(vec![1.0]),
            &DVector::from_vec(vec![1.0]),
        );
        assert!(good.max() < 1e-15);
        let bad = kkt_residuals(
            &qp,
            &DVector::from_vec(vec![1.0]),
            &DVector::from_vec(vec![-1.0]),
        );
        assert!(bad.stationarity > 0.1 && bad.dual_infeasibility > 0.1);
    }

    #[test]
    #[allow(
        clippy::float_cmp,
        reason = "every value is exact in binary or the same quotient"
    )]
    fn each_residual_is_scaled_as_documented() {
        // min ½x² − 2x s.t. x ≤ 2, at points that violate one condition
        // each, every residual by hand (all exact in binary):
        let qp = DenseQp {
            P: DMatrix::identity(1, 1),
            q: DVector::from_vec(vec![-2.0]),
            G: DMatrix::identity(1, 1),
            h: DVector::from_vec(vec![2.0]),
        };
        let at = |x: f64, z: f64| {
            kkt_residuals(
                &qp,
                &DVector::from_vec(vec![x]),
                &DVector::from_vec(vec![z]),
            )
        };
        // x = 3, z = 0: slack 2 − 3 = −1, primal 1 / (1 + ‖h‖) = 1/3;
        // gradient 3 − 2 = 1, stationarity 1 / (1 + 2 + 3 + 0) = 1/6.
        let r = at(3.0, 0.0);
        assert_eq!(r.primal_infeasibility, 1.0 / 3.0);
        assert_eq!(r.stationarity, 1.0 / 6.0);
        assert_eq!((r.dual_infeasibility, r.complementarity), (0.0, 0.0));
        // x = 2.5, z = −0.5: gradient 2.5 − 2 − 0.5 = 0; dual 0.5 / (1 +
        // ‖z‖) = 1/3; slack −0.5, primal 0.5/3 = 1/6; complementarity
        // |(−0.5)(−0.5)| / (1 + |½ 2.5² − 2·2.5|) = 0.25 / 2.875 = 2/23.
        let r = at(2.5, -0.5);
        assert_eq!(r.stationarity, 0.0);
        assert_eq!(r.dual_infeasibility, 1.0 / 3.0);
        assert_eq!(r.primal_infeasibility, 0.5 / 3.0);
        assert_eq!(r.complementarity, 0.25 / 2.875);
        assert_eq!(r.max(), 1.0 / 3.0);
        // x = 3, z = 1: gradient 3 − 2 + 1 = 2, each term of the scale
        // non-zero: stationarity 2 / (1 + 2 + 3 + 1) = 2/7; slack −1,
        // complementarity |1 · (−1)| / (1 + |4.5 − 6|) = 1/2.5.
        let r = at(3.0, 1.0);
        assert_eq!(r.stationarity, 2.0 / 7.0);
        assert_eq!(r.complementarity, 1.0 / 2.5);
        assert_eq!(
            (r.primal_infeasibility, r.dual_infeasibility),
            (1.0 / 3.0, 0.0)
        );
    }
}
