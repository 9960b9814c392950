//! Eq. (17): the closed-form tightening bound `b`.
