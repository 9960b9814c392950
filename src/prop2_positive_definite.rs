//! Proposition 2: `Σ_Ξ(k) ≻ 0`, as a certificate or a typed error.
