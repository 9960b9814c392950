//! Eq. (3): the Luenberger predictor and its steady-state Kalman gain `L`.
