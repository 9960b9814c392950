"""The cost of `ccmpc.Agent.control` called from Python against the Rust step
it wraps, in the same process (docs/performance.md#python-bindings).

    python python/benches/bench_control.py

Agent 2 of §4.4 at its start, in its start cell, with each QP back end: the
Rust loop (`ccmpc.rust_control_seconds`) and the Python loop (`timeit`) run
the same step on the same agent, alternated five times; the overhead of the
binding is the difference of the medians.
"""

import statistics
import timeit

import numpy as np

import ccmpc

SQUARE = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
STARTS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
X_HAT = np.array([1.0, 0.0, -1.0, 0.0])


def main(iterations=2000, repeats=5):
    cell = ccmpc.voronoi_cells(SQUARE, STARTS)[1]
    for backend in ["clarabel", "active_set"]:
        agent = ccmpc.Agent(ccmpc.Scenario.from_toml(f'[controller]\nqp_backend = "{backend}"\n'))
        rust, python = [], []
        for _ in range(repeats):
            rust.append(ccmpc.rust_control_seconds(agent, X_HAT, cell, iterations))
            python.append(
                timeit.timeit(lambda: agent.control(X_HAT, cell).u, number=iterations)
                / iterations
            )
        r, p = statistics.median(rust), statistics.median(python)
        print(
            f"{backend:>10}: Rust step {r * 1e6:8.2f} µs, Agent.control {p * 1e6:8.2f} µs, "
            f"binding overhead {(p - r) * 1e6:6.2f} µs"
        )


if __name__ == "__main__":
    main()
