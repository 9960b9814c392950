//! Discrete algebraic Riccati equation (filter form), solved by the
//! structured doubling algorithm. Owned by the model/observer work.
