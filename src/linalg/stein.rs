//! Stein (discrete Lyapunov) equation `X = A X Aᵀ + Q`. Owned by the
//! model/observer work.
