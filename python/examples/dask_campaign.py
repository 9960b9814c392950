"""A campaign of the crate on a dask.distributed cluster (extension beyond
the paper): every trial a task, ``client.map(ccmpc.run_trial, trials)``,
then the summary the Rust runner writes.

    pip install "./python[dask]"
    python python/examples/dask_campaign.py campaigns/paper_seeds.toml out/paper_seeds_dask \
        [--scheduler tcp://HOST:8786] [--trials N]

Without ``--scheduler`` it starts a ``LocalCluster`` of one worker process
per core, its scheduler sending every task to the workers at once
(``distributed.scheduler.worker-saturation = inf``; a remote scheduler's is
its own configuration). Writes ``OUT/trials.csv`` (in the campaign's trial order),
``OUT/summary.json`` and ``OUT/summary.md``: the rows' values and the
summary are those of ``cargo run --release --example campaign`` on the same
file, the solve-time columns aside (Python writes its numbers in its own
notation, ``1e-05`` where Rust writes ``0.00001``).
"""

import argparse
import csv
import json
import os
import sys

import ccmpc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("campaign", help="a campaign file")
    parser.add_argument("out", help="the output folder")
    parser.add_argument("--scheduler", help="a Dask scheduler's address")
    parser.add_argument("--trials", type=int, help="trials per cell")
    args = parser.parse_args()
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print('error: Dask is not installed: pip install "./python[dask]"', file=sys.stderr)
        return 1
    try:
        campaign = ccmpc.Campaign.from_toml(args.campaign)
        trials = campaign.trials(args.trials)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    os.makedirs(args.out, exist_ok=True)
    cluster = None
    if not args.scheduler:
        # Every task to the workers at once: a campaign's trials are alike and
        # independent, and Dask's default of holding tasks on the scheduler
        # costs a round trip per trial (python/examples/dask_overhead.py).
        import dask

        with dask.config.set({"distributed.scheduler.worker-saturation": float("inf")}):
            cluster = LocalCluster(processes=True, threads_per_worker=1)
    with Client(args.scheduler or cluster) as client:
        futures = client.map(ccmpc.run_trial, trials, pure=False)
        rows = client.gather(futures)
    if cluster is not None:
        cluster.close()
    with open(os.path.join(args.out, "trials.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    summary, markdown = campaign.summarize(rows, args.trials)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, ensure_ascii=False)
        f.write("\n")
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(markdown)
    print(markdown)
    print(f"{len(rows)} trials; trials.csv, summary.json and summary.md in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
