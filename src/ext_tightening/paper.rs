//! The paper's tightening (13)–(17) as a [`TighteningRule`]: `κ = √α`,
//! `α = χ²⁻¹_{(n+p)N_p}(P)`, joint; the bound is
//! [`crate::eq17_closed_form_bound::block_bound`].

use super::{chi_squared_level, CellStatistics, Level, RowBound, TighteningError, TighteningRule};
use crate::eq17_closed_form_bound::block_bound;

/// The rule of [`super::Tightening::Paper`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Paper;

impl TighteningRule for Paper {
    fn kappa(&self, level: &Level, _rows: usize) -> Result<f64, TighteningError> {
        Ok(level.alpha.sqrt())
    }

    fn confidence(&self, _N_p: usize, dof: usize, kappa: f64, _rows: usize) -> f64 {
        chi_squared_level(dof, kappa)
    }

    fn bound(
        &self,
        level: &Level,
        cell: &CellStatistics<'_>,
        _kappa: f64,
    ) -> Result<RowBound, TighteningError> {
        let b = block_bound(cell.H_W, cell.covariances, cell.means, level.alpha)?;
        Ok(RowBound::Fixed(b))
    }
}
