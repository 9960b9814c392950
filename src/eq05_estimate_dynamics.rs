//! Eq. (5): the estimate dynamics written with the estimation error.
