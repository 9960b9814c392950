// The streamed summary against its definitions computed over every row
// and sample, on random runs with ends, gusts and samples on and about
// every window's edges.

use std::collections::BTreeMap;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::qp::QpStatus;

// The summary by its definitions, over the part of the run `extent` says
// was simulated.
fn summarise(
    scenario: &Scenario,
    rows: &[StepRow],
    fine: &[Vec<FineSample>],
    metrics: &[AgentMetrics],
    final_positions: &[[f64; 2]],
    extent: Extent,
) -> Summary {
    let inner_steps = extent.inner_steps.max(1);
    let n_agents = final_positions.len();
    let mut by_agent: Vec<Vec<&StepRow>> = vec![Vec::new(); n_agents];
    for r in rows {
        by_agent[r.agent].push(r);
    }
    let per_agent = (0..n_agents)
        .map(|i| {
            let m = &metrics[i];
            let final_centre = by_agent[i].last().map_or([f64::NAN; 2], |r| r.centre);
            agent_summary(
                i,
                scenario,
                extent.end,
                &fine[i],
                &by_agent[i],
                final_positions[i],
                final_centre,
                (m.err_max, (m.err_sq / inner_steps as f64).sqrt()),
                (m.outside, m.violation),
                (m.estimate_outside, m.tied, m.target_saturated),
                m.outside_region,
            )
        })
        .collect();
    let c = &scenario.controller;
    Summary {
        scenario: scenario.name.clone(),
        agents: n_agents,
        outer_steps: by_agent.first().map_or(0, Vec::len),
        inner_steps: extent.inner_steps,
        seed: scenario.noise.seed,
        noise_enabled: scenario.noise.enabled,
        mu_eps_policy: c.mu_eps,
        target_policy: c.target,
        qp_backend: c.qp_backend,
        centre_lp: c.centre_lp,
        tightening: c.tightening,
        disturbance: c.disturbance,
        input_map: c.input_map,
        alpha: 99.0,
        status_counts: count_statuses(rows.iter()),
        infeasible_steps: rows.iter().filter(|r| r.status.is_infeasible()).count(),
        min_inter_agent_distance: 1.0,
        min_inter_agent_distance_t: 2.0,
        inner_steps_outside_cell: metrics.iter().map(|m| m.outside).sum(),
        inner_steps_outside_region: metrics.iter().map(|m| m.outside_region).sum(),
        rounds_with_ties: extent.rounds_with_ties,
        fast_observer_theoretical_rms_error: 3.0,
        per_agent,
        wall_time_s: 4.0,
        stopped: extent.stopped,
        lost: Vec::new(),
    }
}

fn count_statuses<'a>(rows: impl Iterator<Item = &'a StepRow>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for r in rows {
        *m.entry(r.label.clone()).or_insert(0) += 1;
    }
    m
}

// First time within `band`, and the start of the last stretch within it
// that lasts until `until`.
fn band_times(fine: &[FineSample], band: f64, until: f64) -> (Option<f64>, Option<f64>) {
    let window: Vec<&FineSample> = fine.iter().filter(|s| s.t < until).collect();
    let first = window
        .iter()
        .find(|s| s.distance_to_centre < band)
        .map(|s| s.t);
    let mut settled = None;
    for s in &window {
        if s.distance_to_centre < band {
            settled.get_or_insert(s.t);
        } else {
            settled = None;
        }
    }
    (first, settled)
}

#[allow(clippy::too_many_arguments)]
fn agent_summary(
    agent: usize,
    scenario: &Scenario,
    end: f64,
    fine: &[FineSample],
    rows: &[&StepRow],
    final_position: [f64; 2],
    final_centre: [f64; 2],
    (max_estimation_error, rms_estimation_error): (f64, f64),
    (inner_steps_outside_cell, max_cell_violation): (usize, f64),
    (outer_steps_estimate_outside_region, outer_steps_tied, outer_steps_target_saturated): (
        usize,
        usize,
        usize,
    ),
    inner_steps_outside_region: usize,
) -> AgentSummary {
    let gust = &scenario.gust;
    let has_gust = gust.start < end && gust.end > gust.start;
    let until = if has_gust { gust.start } else { end };
    let (first_within_0_1, settled_within_0_1) = band_times(fine, 0.1, until);
    let (first_within_0_01, settled_within_0_01) = band_times(fine, 0.01, until);
    let mean_offset = |from: f64, to: f64| -> Option<[f64; 2]> {
        let sel: Vec<&&StepRow> = rows.iter().filter(|r| r.t >= from && r.t < to).collect();
        if sel.is_empty() {
            return None;
        }
        let n = sel.len() as f64;
        let dx = sel.iter().map(|r| r.state[0] - r.centre[0]).sum::<f64>() / n;
        let dy = sel.iter().map(|r| r.state[2] - r.centre[1]).sum::<f64>() / n;
        Some([dx, dy])
    };
    let gust_offset = if has_gust {
        mean_offset(0.5 * (gust.start + gust.end.min(end)), gust.end.min(end))
    } else {
        None
    };
    let recovered_distance = if has_gust && gust.end < end {
        let from = end - 0.25 * (end - gust.end);
        let sel: Vec<f64> = fine
            .iter()
            .filter(|s| s.t >= from)
            .map(|s| s.distance_to_centre)
            .collect();
        (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
    } else {
        None
    };
    AgentSummary {
        agent,
        final_position,
        final_centre,
        final_distance: (final_position[0] - final_centre[0])
            .hypot(final_position[1] - final_centre[1]),
        max_estimation_error,
        rms_estimation_error,
        first_within_0_1,
        settled_within_0_1,
        first_within_0_01,
        settled_within_0_01,
        gust_offset_norm: gust_offset.map(|o| o[0].hypot(o[1])),
        gust_offset,
        recovered_distance,
        status_counts: count_statuses(rows.iter().copied()),
        softened_steps: rows
            .iter()
            .filter(|r| r.applied == AppliedInput::Softened)
            .count(),
        shifted_plan_steps: rows
            .iter()
            .filter(|r| matches!(r.applied, AppliedInput::ShiftedPlan(_)))
            .count(),
        clipped_unconstrained_steps: rows
            .iter()
            .filter(|r| r.applied == AppliedInput::ClippedUnconstrained)
            .count(),
        inner_steps_outside_cell,
        max_cell_violation,
        outer_steps_estimate_outside_region,
        inner_steps_outside_region,
        outer_steps_tied,
        outer_steps_target_saturated,
    }
}

// A random run and its gust, stopped at `end` (the duration, or a failure
// in the last round, samples after `end + T_in` dropped as the loop does).
fn random_run(seed: u64) -> (Scenario, Vec<StepRow>, Vec<Vec<FineSample>>, Extent) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(1..4);
    let k = rng.random_range(1..40);
    let period = [0.2, 0.1, 0.05][rng.random_range(0..3)];
    let per_round = rng.random_range(1..6);
    let t_in = period / per_round as f64;
    let mut s = Scenario::default();
    s.timing.T_out = period;
    s.timing.duration = k as f64 * period;
    // Gust edges on outer steps, on samples, between them, or absent.
    let edge = |rng: &mut ChaCha8Rng| match rng.random_range(0..3) {
        0 => rng.random_range(0..=k) as f64 * period,
        1 => rng.random_range(0..=k * per_round) as f64 * t_in,
        _ => rng.random_range(0.0..k as f64 * period * 1.2),
    };
    s.gust.start = edge(&mut rng);
    s.gust.end = if rng.random_bool(0.2) {
        s.gust.start
    } else {
        edge(&mut rng)
    };
    let stop_round = if rng.random_bool(0.5) {
        None
    } else {
        Some(rng.random_range(0..k))
    };
    let rounds = stop_round.map_or(k, |r| r + 1);
    let end = match stop_round {
        None => s.timing.duration,
        Some(r) => (r as f64 + rng.random_range(0..=per_round) as f64 / per_round as f64) * period,
    };
    let labels = ["solved", "infeasible", "softened"];
    let mut rows = Vec::new();
    let mut fine = vec![Vec::new(); n];
    for j in 0..rounds {
        let time = j as f64 * period;
        for agent in 0..n {
            let label = labels[rng.random_range(0..3)];
            rows.push(StepRow {
                t: time,
                agent,
                state: [
                    rng.random_range(-1.0..1.0),
                    0.0,
                    rng.random_range(-1.0..1.0),
                    0.0,
                ],
                centre: [rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)],
                status: if label == "infeasible" {
                    QpStatus::Infeasible
                } else {
                    QpStatus::Solved
                },
                label: label.to_owned(),
                applied: [
                    AppliedInput::Optimal,
                    AppliedInput::ShiftedPlan(1),
                    AppliedInput::ClippedUnconstrained,
                    AppliedInput::Softened,
                ][rng.random_range(0..4)],
                ..row_at(time)
            });
        }
        for (agent, f) in fine.iter_mut().enumerate() {
            for m in 0..per_round {
                let t = time + m as f64 * t_in + t_in;
                if stop_round.is_some() && t > end + t_in {
                    continue;
                }
                // Distances about both bands, so that they are entered and
                // left.
                let d = [0.005, 0.05, 0.5][rng.random_range(0..3)] * (1.0 + agent as f64);
                f.push(FineSample {
                    t,
                    distance_to_centre: d,
                    estimation_error: 0.0,
                });
            }
        }
    }
    let extent = Extent {
        inner_steps: rounds * per_round,
        end,
        stopped: stop_round.map(|_| RunStop {
            reason: "a failure".to_owned(),
            t: end,
            agent: None,
        }),
        rounds_with_ties: 3,
    };
    (s, rows, fine, extent)
}

fn metrics(n: usize) -> Vec<AgentMetrics> {
    (0..n)
        .map(|i| {
            let mut m = AgentMetrics::default();
            // Outside W at the first step of every other agent only.
            m.record(0.1 * i as f64, 0.2, if i % 2 == 0 { 0.1 } else { -0.1 });
            m.record(0.05, -1.0, -1.0);
            m
        })
        .collect()
}

fn streamed(s: &Scenario, rows: &[StepRow], fine: &[Vec<FineSample>], extent: Extent) -> Summary {
    let n = fine.len();
    let mut tally = Tally::new(s, n);
    tally.metrics = metrics(n);
    let mut next = vec![0; n];
    for round in rows.chunks(n) {
        let time = round[0].t;
        tally.round(time);
        round.iter().for_each(|r| tally.row(r));
        // This round's samples: those up to the next round's time.
        for (agent, f) in fine.iter().enumerate() {
            while next[agent] < f.len() && f[next[agent]].t <= time + s.timing.T_out * (1.0 + 1e-9)
            {
                tally.fine(agent, f[next[agent]]);
                next[agent] += 1;
            }
        }
    }
    tally.finish(
        s,
        Totals {
            final_positions: vec![[0.5, 0.5]; n],
            alpha: 99.0,
            min_dist: (1.0, 2.0),
            fast_observer_rms: 3.0,
            extent,
            wall_time_s: 4.0,
        },
    )
}

fn batch(s: &Scenario, rows: &[StepRow], fine: &[Vec<FineSample>], extent: Extent) -> Summary {
    let n = fine.len();
    summarise(s, rows, fine, &metrics(n), &vec![[0.5, 0.5]; n], extent)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(17), ..ProptestConfig::default() })]

    #[test]
    fn the_streamed_summary_is_the_batch_summary(seed in any::<u64>()) {
        let (s, rows, fine, extent) = random_run(seed);
        let copy = Extent { stopped: extent.stopped.clone(), ..extent };
        let a = streamed(&s, &rows, &fine, extent);
        let b = batch(&s, &rows, &fine, copy);
        prop_assert_eq!(a, b);
    }
}

#[test]
fn the_random_runs_reach_every_window() {
    // The property test above compares windows that are not empty: gust
    // offsets, recovered distances and settled bands all occur.
    let (mut offsets, mut recovered, mut settled, mut stopped) = (0, 0, 0, 0);
    for seed in 0..300 {
        let (s, rows, fine, extent) = random_run(seed);
        stopped += usize::from(extent.stopped.is_some());
        let b = batch(&s, &rows, &fine, extent);
        for a in &b.per_agent {
            offsets += usize::from(a.gust_offset.is_some());
            recovered += usize::from(a.recovered_distance.is_some());
            settled += usize::from(a.settled_within_0_01.is_some());
        }
    }
    assert!(
        offsets > 50 && recovered > 50 && settled > 50 && stopped > 50,
        "{offsets} {recovered} {settled} {stopped}"
    );
}

// A position outside `W` is counted apart from (and also as) one outside
// the cell; one on `W`'s boundary is inside.
#[test]
fn a_true_position_outside_w_is_counted_apart() {
    let mut m = AgentMetrics::default();
    m.record(0.0, 0.5, 0.2);
    m.record(0.0, 0.5, -0.1);
    m.record(0.0, -0.1, 0.0);
    assert_eq!((m.outside, m.outside_region), (2, 1));
}

// One inner step at a time, by hand: the largest error and the sum of the
// squared errors (0.09 + 0.16 + 0.01 + 0.04 + 0 = 0.30); a true position
// on its cell's boundary (v = 0) or on W's (w = 0) is inside.
#[test]
#[allow(clippy::float_cmp)] // the largest of the inputs is one of them, to the bit
fn inner_steps_are_measured_by_hand() {
    let mut m = AgentMetrics::default();
    m.record(0.3, 0.0, 0.0);
    m.record(0.4, 0.2, -0.1);
    m.record(0.1, -0.5, 0.3);
    m.record(0.2, 0.1, 0.4);
    m.record(0.0, -0.1, 0.5);
    assert_eq!(m.err_max, 0.4);
    assert!((m.err_sq - 0.30).abs() < 1e-15, "{}", m.err_sq);
    assert_eq!((m.outside, m.violation), (2, 0.2));
    assert_eq!(m.outside_region, 3);
}

// A row of agent 0 at `t`, the agent at `(0.5, −0.5)` and its centre at
// the origin.
fn row_at(t: f64) -> StepRow {
    StepRow {
        t,
        agent: 0,
        state: [0.5, 0.0, -0.5, 0.0],
        z: 5.0,
        x_hat: [0.0; 4],
        centre: [0.0, 0.0],
        radius: 1.0,
        status: QpStatus::Solved,
        label: "solved".to_owned(),
        applied: AppliedInput::Optimal,
        command: [0.0; 2],
        plan: None,
        solve_us: 1.0,
        mean_backoff: 0.0,
        confidence: None,
        cell: Vec::new(),
    }
}

// What the tally keeps after each round at `time` is what its windows may
// still need, no more (memory bounded by the windows) and no less: the
// samples from `time − T_out / 2` on; the rows in the gust, `start ≤ t <
// end`, from the gust offset's start for a run that ends at `time` on; the
// samples from the gust's end on and from the recovered distance's start,
// less a period, on. Times are multiples of 1/16 s, so that samples and
// rows fall exactly on every window's edge.
#[test]
fn a_round_keeps_what_its_windows_still_need() {
    let mut s = Scenario::default();
    s.timing.T_out = 0.25;
    s.gust.start = 1.0;
    s.gust.end = 2.0;
    let mut tally = Tally::new(&s, 1);
    let (mut samples, mut rows) = (Vec::new(), Vec::new());
    for j in 0..=16 {
        let time = f64::from(j) * 0.25;
        tally.round(time);
        let a = &tally.agents[0];
        let pending: Vec<f64> = a.pending.iter().map(|s| s.t).collect();
        let want: Vec<f64> = samples
            .iter()
            .copied()
            .filter(|&t| t >= time - 0.125)
            .collect();
        assert_eq!(pending, want, "samples kept at {time}");
        let offset_from = 0.5 * (1.0 + time.min(2.0));
        let gust_rows: Vec<f64> = a.gust_rows.iter().map(|r| r.0).collect();
        let want: Vec<f64> = rows
            .iter()
            .copied()
            .filter(|&t| (1.0..2.0).contains(&t) && t >= offset_from)
            .collect();
        assert_eq!(gust_rows, want, "rows kept at {time}");
        let recovery_from = time - 0.25 * (time - 2.0) - 0.25;
        let recovery: Vec<f64> = a.recovery.iter().map(|r| r.0).collect();
        let want: Vec<f64> = samples
            .iter()
            .copied()
            .filter(|&t| t >= 2.0 && t >= recovery_from)
            .collect();
        assert_eq!(recovery, want, "recovery samples kept at {time}");
        tally.row(&row_at(time));
        rows.push(time);
        for m in 1..=4 {
            let t = time + f64::from(m) * 0.0625;
            tally.fine(
                0,
                FineSample {
                    t,
                    distance_to_centre: 0.05,
                    estimation_error: 0.0,
                },
            );
            samples.push(t);
        }
    }
}
