//! Eq. (2): zero-order-hold discretisation, `Σ_δ` (Van Loan) and `μ_δ`.
