//! Where the library's parallel loops run.
//!
//! The loops over agents (their cells, their steps, their vehicles' inner
//! steps) run on rayon's pool. Called from a thread outside the pool, each
//! loop takes rayon's "cold" path: the loop is injected into the pool, a
//! worker is woken and the caller blocks until the worker is done. With a
//! pool of one thread that hand-over runs nothing in parallel and costs
//! two context switches per loop, three loops per outer step: a quarter of
//! the wall time of the §4.4 run with `RAYON_NUM_THREADS=1`
//! (docs/performance.md#the-inner-loop-on-fixed-size-data). So with one thread,
//! and only from outside the pool, the loops run on the calling thread, in
//! the same order and on the same data: the same results either way (each
//! item is computed alone and the results are collected in index order).

/// Whether a parallel loop should run on the calling thread instead: the
/// pool has one thread and this thread is not in it.
pub(crate) fn on_caller() -> bool {
    #[cfg(test)]
    if let Some(forced) = tests::FORCED.get() {
        return forced;
    }
    rayon::current_num_threads() == 1 && rayon::current_thread_index().is_none()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::cell::Cell;

    thread_local! {
        /// The unit tests' choice of the loops' route on this thread
        /// (`None`: [`on_caller`]'s rule).
        pub(crate) static FORCED: Cell<Option<bool>> = const { Cell::new(None) };
    }

    /// `f` with the loops of this thread on the caller (`true`) or on the
    /// pool (`false`).
    pub(crate) fn with_route<R>(on_caller: bool, f: impl FnOnce() -> R) -> R {
        FORCED.set(Some(on_caller));
        let r = f();
        FORCED.set(None);
        r
    }

    #[test]
    fn only_a_one_thread_pool_called_from_outside_runs_on_the_caller() {
        let pool = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .expect("a pool")
        };
        // Inside a pool's worker the loop stays on rayon (no hand-over).
        assert!(!pool(1).install(on_caller));
        assert!(!pool(2).install(on_caller));
        // From outside, the global pool's size decides; the tests' global
        // pool has the machine's cores (unless RAYON_NUM_THREADS says).
        let expected = rayon::current_num_threads() == 1;
        assert_eq!(on_caller(), expected);
        assert!(with_route(true, on_caller) && !with_route(false, on_caller));
        assert_eq!(on_caller(), expected, "the choice is undone");
    }

    #[test]
    fn both_routes_give_the_same_run_to_the_bit() {
        // 2 s of the §4.4 run and of nine agents on a jittered grid, the
        // active set with the enumeration's centres: on the caller and on
        // the pool, every row (but its wall time) and every 10 ms sample
        // the same.
        use crate::experiment::{run, QpBackendChoice, Scenario};
        let grid = Scenario::default().with_grid(3, 7).expect("a grid");
        for mut s in [Scenario::default(), grid] {
            s.timing.duration = 2.0;
            s.controller.qp_backend = QpBackendChoice::ActiveSet;
            s.controller.centre_lp = crate::CentreRoute::Enumeration;
            let [mut a, mut b] = [true, false].map(|r| with_route(r, || run(&s).expect("run")));
            for r in a.rows.iter_mut().chain(b.rows.iter_mut()) {
                r.solve_us = 0.0;
            }
            assert!(a.rows.len() >= 10 * 4);
            // (no dump of the whole runs on failure)
            assert!(a.rows == b.rows, "the rows differ");
            assert!(a.fine == b.fine, "the 10 ms samples differ");
        }
    }
}
