//! Proposition 1: `Σ_δ ≻ 0` and the recursions for `Σ_ε(k) ≻ 0` and `μ_ε(k)`.
