//! Eq. (9): the block lower-triangular Toeplitz matrices of the predictions.
