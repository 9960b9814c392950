//! Where the library's parallel loops run.
//!
//! Loops over agents run on rayon's pool, except that with a one-thread pool,
//! called from outside it, they run on the calling thread (rayon's cold-path
//! hand-over cost a quarter of the §4.4 run's wall time,
//! docs/performance.md#the-inner-loop-on-fixed-size-data). Both routes give the
//! same results: each item is computed alone, collected in index order.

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

    /// Runs `f` with this thread's loops on the caller (`true`) or the pool.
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
