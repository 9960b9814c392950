"""Dask's cost per trial of a campaign, against `run_trial` in a loop
(docs/python.md#campaigns).

    python python/examples/dask_overhead.py campaigns/paper_seeds.toml --trials 16 --rounds 15

Takes the first `--trials` trials per cell of the campaign and times, in
`--rounds` rounds, `ccmpc.run_trial` called in a loop in this process, then
`client.map(ccmpc.run_trial, specs)` with `client.gather` on each of two
`LocalCluster`s of one worker process with one thread, both started and
warmed before the first round: one with Dask's default scheduler
(`distributed.scheduler.worker-saturation`, which holds tasks back on the
scheduler and sends a worker its next task as one ends) and one with
`worker-saturation = inf` (every task sent to the worker at once, as
`dask_campaign.py` starts its cluster); and, on each cluster, the same
map of a function that does nothing with the spec: Dask's own cost per
task. Prints each round's times and ratios to the loop, then the medians. Needs the `dask` extra
(`pip install "./python[dask]"`).
"""

import argparse
import statistics
import time

import ccmpc


def nothing(spec):
    """A task that does no work: what Dask itself costs per task."""
    return spec.trial


def cluster(saturation):
    """A one-worker cluster whose scheduler has `saturation` (None: Dask's)."""
    import dask
    from dask.distributed import Client, LocalCluster

    settings = {} if saturation is None else {"distributed.scheduler.worker-saturation": saturation}
    with dask.config.set(settings):
        c = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    return c, Client(c)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("campaign", help="the campaign's TOML file")
    parser.add_argument("--trials", type=int, default=16, help="trials per cell")
    parser.add_argument("--rounds", type=int, default=15, help="rounds")
    args = parser.parse_args()

    campaign = ccmpc.Campaign.from_toml(args.campaign)
    specs = campaign.trials(args.trials)
    clusters = {"default": cluster(None), "inf": cluster(float("inf"))}
    ratios = {name: [] for name in clusters}
    empty = {name: [] for name in clusters}
    try:
        for _, client in clusters.values():
            client.gather(client.map(ccmpc.run_trial, specs[:4], pure=False))
        for r in range(args.rounds):
            start = time.perf_counter()
            for spec in specs:
                ccmpc.run_trial(spec)
            looped = time.perf_counter() - start
            line = [f"round {r + 1}: loop {looped:.2f} s"]
            for name, (_, client) in clusters.items():
                start = time.perf_counter()
                client.gather(client.map(ccmpc.run_trial, specs, pure=False))
                mapped = time.perf_counter() - start
                ratios[name].append(mapped / looped)
                start = time.perf_counter()
                client.gather(client.map(nothing, specs, pure=False))
                empty[name].append((time.perf_counter() - start) / len(specs))
                line.append(
                    f"{name} {mapped:.2f} s ({ratios[name][-1]:.3f}), "
                    f"{empty[name][-1] * 1e3:.2f} ms a task that does nothing"
                )
            print(", ".join(line), flush=True)
    finally:
        for c, client in clusters.values():
            client.close()
            c.close()
    for name, rs in ratios.items():
        print(
            f"worker-saturation {name}: {len(specs)} trials, median ratio "
            f"{statistics.median(rs):.3f} (from {min(rs):.3f} to {max(rs):.3f}); "
            f"median {statistics.median(empty[name]) * 1e3:.2f} ms a task that does nothing"
        )


if __name__ == "__main__":
    main()
