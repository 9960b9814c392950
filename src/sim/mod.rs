//! The simulation of §4: the nonlinear quadrotor, its inner loops and the
//! closed loop. Owned by the experiment work (issue 4).
