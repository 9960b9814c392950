//! Eq. (15): the covariance `Σ_Ξ` and the mean `μ_Ξ` of the disturbance vector `Ξ`.
