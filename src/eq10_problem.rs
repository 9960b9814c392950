//! Eq. (10): the chance-constrained MPC problem as QP data, and the input set (10c).
