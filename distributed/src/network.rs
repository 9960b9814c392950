//! The `[network]` section of a scenario (how the agents exchange their
//! estimates, and what is injected on the links) and the report of what
//! the network did to a run.

use serde::{Deserialize, Serialize};

use ccmpc::linalg::Num;

use crate::Error;

/// How the agents exchange their estimates (`[network] mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Each agent waits for every estimate of step `k` before it computes
    /// its cell: the in-process run, bit for bit.
    #[default]
    Lockstep,
    /// The agents keep time (outer step `k` starts `k T_out` after the
    /// common start, in wall time scaled by `time_scale`); each waits at
    /// most `deadline` into the step for the estimates of step `k`, then
    /// uses the newest estimate it has of each other agent, however old.
    Deadline,
}

/// The `[network]` section of a scenario file: an extension read by this
/// crate only (the library's loader refuses it as an unknown field). Its
/// times are in simulated seconds; the agents' clocks run them at
/// `time_scale` wall seconds per simulated second.
///
/// `deadline` mode: what an agent receives is delayed and dropped on
/// purpose, per link and message, by seeded draws ([`Network::link`]):
/// the estimate of step `k` that agent `sender` publishes reaches agent
/// `receiver` `latency ± jitter` (uniform) after it arrives, or never with
/// probability `loss`. An agent at step `k` uses, of each other agent, the
/// newest estimate of a step `≤ k` that has reached it by then, held as it
/// is (no prediction of where that agent went since: the paper assumes
/// every estimate is current and says nothing of stale ones); before any,
/// the scenario's start, which is every agent's estimate of step 0. The
/// step of the estimate used is recorded (`network.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Network {
    /// The exchange.
    pub mode: Mode,
    /// How long into outer step `k` an agent waits for the estimates of
    /// step `k`, s, in `(0, T_out)` (`deadline` mode only).
    pub deadline: f64,
    /// The delay added to every message, s (`deadline` mode only).
    pub latency: f64,
    /// The half-width of the uniform spread around `latency`, s, at most
    /// `latency` (`deadline` mode only).
    pub jitter: f64,
    /// The probability that a message is dropped, in `[0, 1]` (`deadline`
    /// mode only).
    pub loss: f64,
    /// The seed of the delays and drops.
    pub seed: u64,
    /// Wall seconds per simulated second of the agents' clocks (`deadline`
    /// mode only), in `(0, 1000]`: 1 runs in real time, 0.1 ten times
    /// faster.
    pub time_scale: f64,
}

impl Default for Network {
    /// `lockstep`; for `deadline`, a wait of 0.05 s, no delay, no loss,
    /// seed 0, real time.
    fn default() -> Self {
        Self {
            mode: Mode::Lockstep,
            deadline: 0.05,
            latency: 0.0,
            jitter: 0.0,
            loss: 0.0,
            seed: 0,
            time_scale: 1.0,
        }
    }
}

impl Network {
    /// Checks the section against the scenario's outer period `t_out`, s.
    ///
    /// # Errors
    /// [`Error::Other`] naming the field, its value and what it must be:
    /// a `deadline` outside `(0, t_out)`, a negative or non-finite
    /// `latency`, a `jitter` outside `[0, latency]`, a `loss` outside
    /// `[0, 1]`, a `time_scale` outside `(0, 1000]`; and in
    /// `lockstep` mode, any delay or loss (it has none to inject).
    pub fn validate(&self, t_out: f64) -> Result<(), Error> {
        let bad = |field: &str, value: f64, expected: &str| {
            Err(Error::Other(format!(
                "[network] {field} = {}: expected {expected}",
                Num(value)
            )))
        };
        if !(self.deadline > 0.0 && self.deadline < t_out) {
            return bad(
                "deadline",
                self.deadline,
                &format!("a time in (0, T_out = {}) s", Num(t_out)),
            );
        }
        if !(self.latency >= 0.0 && self.latency.is_finite()) {
            return bad("latency", self.latency, "a finite time ≥ 0 s");
        }
        if !(self.jitter >= 0.0 && self.jitter <= self.latency) {
            return bad(
                "jitter",
                self.jitter,
                &format!(
                    "a time in [0, latency = {}] s (the delay latency ± jitter is never negative)",
                    Num(self.latency)
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.loss) {
            return bad("loss", self.loss, "a probability in [0, 1]");
        }
        if !(self.time_scale > 0.0 && self.time_scale <= 1e3) {
            return bad("time_scale", self.time_scale, "a factor in (0, 1000]");
        }
        if self.mode == Mode::Lockstep && (self.latency > 0.0 || self.loss > 0.0) {
            return Err(Error::Other(format!(
                "[network] latency = {} and loss = {} need mode = \"deadline\": lockstep waits \
                 for every estimate and injects nothing",
                Num(self.latency),
                Num(self.loss)
            )));
        }
        Ok(())
    }

    /// What the link from `sender` to `receiver` does to the estimate of
    /// step `k`: `None` if it drops it, else the delay it adds, s of
    /// simulated time. A pure function of (`seed`, `receiver`, `sender`,
    /// `k`): the draws do not depend on the order in which messages
    /// arrive, and a test can recompute them.
    #[must_use]
    pub fn link(&self, receiver: usize, sender: usize, k: usize) -> Option<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        // One stream per message: 16 bits of receiver and of sender, 32 of
        // the step (a scenario has fewer agents and steps).
        rng.set_stream(((receiver as u64) << 48) | ((sender as u64 & 0xffff) << 32) | k as u64);
        let dropped = rng.random::<f64>() < self.loss;
        let u: f64 = rng.random_range(-1.0..=1.0);
        (!dropped).then_some(self.latency + self.jitter * u)
    }
}

/// What the network did to a run (`network.json` of `fleet`): how old the
/// estimates used were, how late the steps started, and whether the cells
/// the agents computed from them overlapped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NetworkReport {
    /// The `[network]` section of the run.
    pub network: Network,
    /// The rounds recorded.
    pub rounds: usize,
    /// Estimates of other agents used (one per agent, other agent present
    /// and round).
    pub estimates_used: usize,
    /// Their mean age, outer steps.
    pub mean_age_steps: f64,
    /// Their largest age, outer steps.
    pub max_age_steps: usize,
    /// The share of them that were of the current step.
    pub current_share: f64,
    /// The largest delay of a step's start after its time, s of simulated
    /// time (0 in lockstep).
    pub max_lag_s: f64,
    /// Rounds in which two agents' cells overlap by more than
    /// [`OVERLAP_REL`](crate::OVERLAP_REL) times the area of `W`.
    pub rounds_with_overlap: usize,
    /// Pairs of cells (per round, summed) that overlap so.
    pub overlapping_pairs: usize,
    /// The largest such overlap, m².
    pub largest_overlap_m2: f64,
    /// The messages refused as malformed or inconsistent with the run
    /// (`crate::Rejections`), per kind and reason: those the `fleet`
    /// process refused (records, ends) and those its agents report in
    /// their ends (estimates, the fleet's words; an agent lost reports
    /// none). An estimate refused by three agents counts three times.
    /// Empty in a run that nobody disturbed.
    #[serde(default)]
    pub rejected: crate::Rejections,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The link draws: a pure function of (seed, receiver, sender, step),
    /// dropping a share `loss` of the messages (within five standard
    /// deviations of the binomial count over 20 000 draws), their delays
    /// uniform in `latency ± jitter` (mean within five standard errors).
    #[test]
    fn the_links_drop_and_delay_as_drawn() {
        let n = Network {
            mode: Mode::Deadline,
            latency: 0.04,
            jitter: 0.03,
            loss: 0.3,
            seed: 5,
            ..Network::default()
        };
        assert_eq!(n.link(1, 2, 7), n.link(1, 2, 7));
        let draws: Vec<Option<f64>> = (0..20_000)
            .map(|m| n.link(m % 4, (m / 4) % 4, m / 16))
            .collect();
        let dropped = draws.iter().filter(|d| d.is_none()).count() as f64;
        let (count, p) = (draws.len() as f64, n.loss);
        assert!(
            (dropped - count * p).abs() < 5.0 * (count * p * (1.0 - p)).sqrt(),
            "{dropped}"
        );
        let delays: Vec<f64> = draws.into_iter().flatten().collect();
        assert!(delays.iter().all(|d| (0.01..=0.07).contains(d)));
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        let se = 0.03 / 3f64.sqrt() / (delays.len() as f64).sqrt();
        assert!((mean - 0.04).abs() < 5.0 * se, "{mean}");
        // Another seed, other draws; no loss, every message through.
        let other = Network {
            seed: 6,
            ..n.clone()
        };
        assert!((0..100).any(|k| other.link(0, 1, k) != n.link(0, 1, k)));
        let lossless = Network { loss: 0.0, ..n };
        assert!((0..1000).all(|k| lossless.link(0, 1, k).is_some()));
    }
}
