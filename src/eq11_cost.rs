//! Eq. (11): the condensed quadratic cost.
