"""Campaigns from Python (extension beyond the paper): the trials as
picklable specs in the runner's order, run one by one or on a Dask cluster,
give the Rust runner's rows and summary (the solve times aside)."""

import csv
import json
import os
import pathlib
import pickle

import pytest

import ccmpc

REPO = pathlib.Path(__file__).resolve().parents[2]

# Two fleets, two cells, two trials per cell of 0.6 s.
CAMPAIGN = f"""
name = "python"
seed = 9
trials = 2
duration = 0.6

[[fleets]]
scenario = "{REPO / 'scenarios' / 'paper.toml'}"

[[fleets]]
random = {{ agents = [4, 5], sides = 5, diameter = 40.0, starts = "clustered" }}

[grid]
tightening = ["paper", "bonferroni"]
"""

TIMING = ("solve_us_p50", "solve_us_p99")


def untimed(row):
    """The row without its solve times, an empty text as None (trials.csv
    writes both as an empty cell)."""
    return {k: (None if v == "" else v) for k, v in row.items() if k not in TIMING}


def parsed(text):
    """A trials.csv cell as the row's value: empty is None, then an int, a
    float or the text."""
    if text == "":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def rust_rows(out):
    with open(out / "trials.csv", newline="") as f:
        return [{k: parsed(v) for k, v in row.items()} for row in csv.DictReader(f)]


def key(row):
    return (row["fleet"], row["tightening"], row["trial"])


def untimed_summary(summary):
    cells = summary["cells"]
    assert all(all(t in c for t in TIMING) for c in cells)
    return {**summary, "cells": [untimed(c) for c in cells]}


def untimed_markdown(text):
    """summary.md with the last two columns (the solve times) of the table
    that names them left out."""
    out, timing = [], False
    for line in text.splitlines():
        if not line.startswith("|"):
            timing = False
        elif "solve p50" in line:
            timing = True
        elif timing and not line.startswith("|---"):
            line = "|".join(line.split("|")[:-3])
        out.append(line)
    return out


@pytest.fixture(scope="module")
def campaign():
    return ccmpc.Campaign.from_toml(CAMPAIGN)


@pytest.fixture(scope="module")
def rust_run(tmp_path_factory, campaign):
    out = tmp_path_factory.mktemp("rust") / "out"
    campaign.run(str(out))
    return out


def test_the_trials_are_in_the_runners_order(campaign):
    specs = campaign.trials()
    assert len(specs) == 2 * 2 * 2
    order = [(s.fleet, s.policy["tightening"], s.trial) for s in specs]
    assert order == [
        (f, t, k) for f in (0, 1) for t in ("paper", "bonferroni") for k in (0, 1)
    ]
    assert repr(campaign) == 'Campaign("python", seed 9, 2 fleets, 2 cells, 2 trials per cell)'
    assert len(campaign.trials(3)) == 12


def test_a_trial_spec_survives_pickling(campaign):
    spec = campaign.trials()[5]
    back = pickle.loads(pickle.dumps(spec))
    assert back == spec
    assert back is not spec
    assert untimed(ccmpc.run_trial(back)) == untimed(ccmpc.run_trial(spec))
    assert ccmpc.TrialSpec.from_json(spec.to_json()) == spec
    with pytest.raises(ValueError, match="a trial spec: "):
        ccmpc.TrialSpec.from_json('{"fleet": 0}')


def test_trials_run_one_by_one_are_the_rust_runners_rows(campaign, rust_run):
    rows = [ccmpc.run_trial(s) for s in campaign.trials()]
    with open(rust_run / "trials.csv") as f:
        header = f.readline().strip().split(",")
    assert list(rows[0]) == header
    expected = sorted((untimed(r) for r in rust_rows(rust_run)), key=key)
    assert sorted((untimed(r) for r in rows), key=key) == expected
    # In any order, and with a repeat, the summary is the runner's.
    summary, markdown = campaign.summarize(list(reversed(rows)) + rows[:1])
    with open(rust_run / "summary.json") as f:
        assert untimed_summary(summary) == untimed_summary(json.load(f))
    with open(rust_run / "summary.md") as f:
        assert untimed_markdown(markdown) == untimed_markdown(f.read())


def test_rows_of_another_campaign_are_refused(campaign):
    row = ccmpc.run_trial(campaign.trials()[0])
    with pytest.raises(ValueError, match=r"records\[1\] = fleet 0, policy paper / shift_previous_plan / paper, trial 7: expected a trial of this campaign"):
        campaign.summarize([row, {**row, "trial": 7}])
    with pytest.raises(ValueError, match=r"rows\[0\]: not a row: "):
        campaign.summarize([{"fleet": 0}])
    with pytest.raises(ValueError, match="trials = 0"):
        campaign.trials(0)


def test_a_bad_campaign_is_refused_with_its_field():
    with pytest.raises(ValueError, match="trials = 0: expected"):
        ccmpc.Campaign.from_toml(CAMPAIGN.replace("trials = 2", "trials = 0"))
    shipped = REPO / "campaigns" / "paper_seeds.toml"
    c = ccmpc.Campaign.from_toml(str(shipped))
    assert (c.name, c.trials_per_cell) == ("paper_seeds", 1000)


def test_trials_on_a_dask_cluster_are_the_rust_runners_rows(campaign, rust_run):
    """On a LocalCluster of two worker processes, the rows of every trial
    are the Rust runner's. Skipped without Dask unless CCMPC_REQUIRE_DASK is
    set (as .ci/run sets it, having installed the extra)."""
    if os.environ.get("CCMPC_REQUIRE_DASK"):
        from dask.distributed import Client, LocalCluster
    else:
        distributed = pytest.importorskip("dask.distributed")
        Client, LocalCluster = distributed.Client, distributed.LocalCluster
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            rows = client.gather(client.map(ccmpc.run_trial, campaign.trials(), pure=False))
    expected = sorted((untimed(r) for r in rust_rows(rust_run)), key=key)
    assert sorted((untimed(r) for r in rows), key=key) == expected
    summary, _ = campaign.summarize(rows)
    with open(rust_run / "summary.json") as f:
        assert untimed_summary(summary) == untimed_summary(json.load(f))
