//! Eq. (13): the chi-squared level `α` of the disturbance ellipsoid.
