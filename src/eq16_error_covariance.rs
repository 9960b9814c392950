//! Eq. (16): the covariance `Σ_E` of the stacked estimation error.
