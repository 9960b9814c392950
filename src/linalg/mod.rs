//! Dense linear algebra that nalgebra does not provide: input validation,
//! the discrete algebraic Riccati equation, the Stein (discrete Lyapunov)
//! equation, spectral radius and positive-definiteness certificates.

pub mod dare;
mod number;
pub mod stein;
mod validate;

pub use number::Num;
pub(crate) use validate::{
    check_finite, check_finite_vec, check_positive, check_shape, check_square, check_symmetric,
    check_vec_len, same_bits, symmetrize,
};
pub use validate::{cholesky_certificate, spectral_radius, InputError, PdCertificate};
