//! Eq. (14): the tightening bound solved numerically as a second-order-cone program.
