//! Eq. (8): the stacked prediction of the estimation error.
