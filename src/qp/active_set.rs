//! Dense dual active-set QP solver (Goldfarb–Idnani), warm-started from the
//! previous active set. Owned by the benchmarks work (issue 6).
