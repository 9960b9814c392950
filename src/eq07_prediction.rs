//! Eq. (7): the stacked prediction of the estimated state.
