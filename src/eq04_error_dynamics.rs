//! Eq. (4): the estimation-error dynamics `ε(k+1) = A_L ε(k) + δ(k) − L γ(k)`.
