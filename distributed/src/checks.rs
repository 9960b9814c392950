//! What every message received is checked for before it is used, and the
//! count of those refused (`network.json`'s `rejected`).
//!
//! A message is decoded with a size limit per kind ([`Kind::limit`]) and
//! without trailing bytes ([`decode_checked`]), then checked against the
//! run ([`RunShape`]): its agent must be the agent of the key it came on,
//! its step one of the run and not past what its sender can have reached,
//! its lengths the run's and its numbers finite where the run has only
//! finite ones. A message that fails is dropped and counted
//! ([`Rejections`]), never the end of an agent or of the run. These checks
//! refuse what is malformed or inconsistent; a well-formed message with
//! forged values passes them (there is no authentication).

use std::collections::BTreeMap;

use bincode::Options;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::{End, Estimate, Record, Stop};

/// The kind of a message, by its key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// An agent's [`Estimate`] (`…/agent/<id>/estimate`).
    Estimate,
    /// An agent's [`Record`] (`…/agent/<id>/record`).
    Record,
    /// An agent's [`End`] (`…/agent/<id>/end`).
    End,
    /// The fleet's [`Stop`].
    Stop,
    /// The fleet's [`crate::Start`].
    Start,
}

impl Kind {
    /// The largest payload of this kind, bytes: 64 KiB for an estimate or
    /// an end (a few hundred bytes in the paper's run), 1 MiB for a record
    /// (its path has one point per inner step: about 4 KiB per outer step
    /// of 200 inner steps), 1 KiB for the fleet's words.
    #[must_use]
    pub const fn limit(self) -> usize {
        match self {
            Self::Estimate | Self::End => 64 << 10,
            Self::Record => 1 << 20,
            Self::Stop | Self::Start => 1 << 10,
        }
    }
}

/// Why a message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// Longer than its kind's [`Kind::limit`].
    TooLarge,
    /// Not a message of its kind (random bytes, a truncated message, a
    /// length past its end).
    Undecodable,
    /// A message of its kind followed by more bytes.
    TrailingBytes,
    /// Its agent is not the agent of its key, or not one of the run's.
    WrongAgent,
    /// Its step is not one of the run's, or not one that its sender can
    /// have reached yet, or one already past (a record of a step gathered,
    /// an end not asked for).
    WrongStep,
    /// A length that is not the run's (an estimate's `x̂` or reference, a
    /// record's agents, path or samples).
    WrongSize,
    /// A number that is NaN or infinite where the run's are finite.
    NotFinite,
    /// A second record or end of the same agent and step (the fleet keeps
    /// the first).
    Duplicate,
}

/// Messages refused, per kind and reason (`network.json`'s `rejected`:
/// `{"estimate": {"undecodable": 3}, …}`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Rejections(pub BTreeMap<Kind, BTreeMap<Reason, u64>>);

impl Rejections {
    /// One more message of `kind` refused for `reason`.
    pub fn add(&mut self, kind: Kind, reason: Reason) {
        self.add_n(kind, reason, 1);
    }

    /// `count` more (saturating).
    pub fn add_n(&mut self, kind: Kind, reason: Reason, count: u64) {
        if count > 0 {
            let c = self.0.entry(kind).or_default().entry(reason).or_default();
            *c = c.saturating_add(count);
        }
    }

    /// Adds every count of `other`.
    pub fn merge(&mut self, other: &Self) {
        for (&kind, reasons) in &other.0 {
            for (&reason, &count) in reasons {
                self.add_n(kind, reason, count);
            }
        }
    }

    /// The count of `kind` refused for `reason`.
    #[must_use]
    pub fn count(&self, kind: Kind, reason: Reason) -> u64 {
        self.0
            .get(&kind)
            .and_then(|r| r.get(&reason))
            .copied()
            .unwrap_or(0)
    }

    /// The count of `kind` refused, every reason.
    #[must_use]
    pub fn of(&self, kind: Kind) -> u64 {
        self.0
            .get(&kind)
            .map_or(0, |r| r.values().fold(0, |a, &c| a.saturating_add(c)))
    }

    /// Whether nothing was refused.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// Decodes a message of `kind`: at most [`Kind::limit`] bytes, the
/// encoding of [`crate::encode`] (`bincode::serialize`: fixed-width
/// little-endian integers), every byte used.
///
/// # Errors
/// [`Reason::TooLarge`], [`Reason::Undecodable`] or
/// [`Reason::TrailingBytes`].
pub fn decode_checked<T: DeserializeOwned + Serialize>(
    bytes: &[u8],
    kind: Kind,
) -> Result<T, Reason> {
    let limit = kind.limit();
    if bytes.len() > limit {
        return Err(Reason::TooLarge);
    }
    let options = bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
        .with_limit(limit as u64);
    let value: T = options
        .allow_trailing_bytes()
        .deserialize(bytes)
        .map_err(|e| match *e {
            bincode::ErrorKind::SizeLimit => Reason::TooLarge,
            _ => Reason::Undecodable,
        })?;
    // With fixed-width integers an encoding's length is that of the value
    // it decodes to: more bytes than that are trailing.
    match options.serialized_size(&value) {
        Ok(used) if used == bytes.len() as u64 => Ok(value),
        _ => Err(Reason::TrailingBytes),
    }
}

/// What a run's messages must agree with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunShape {
    /// The run's agents.
    pub agents: usize,
    /// Its outer steps.
    pub outer_steps: usize,
    /// The length of an estimate `x̂`.
    pub estimate_len: usize,
    /// The points of a reference (`N_p`).
    pub reference_len: usize,
    /// The inner steps of an outer step: the most points of a record's
    /// path (and of its 10 ms samples).
    pub inner_steps: usize,
}

impl RunShape {
    /// The shape of a run of the scenario `s`, of `outer_steps` steps.
    ///
    /// # Errors
    /// As [`ccmpc::experiment::VehicleRun::new`] (agent 0 of `s` is built
    /// for its lengths).
    pub fn of(
        s: &ccmpc::experiment::Scenario,
        outer_steps: usize,
    ) -> Result<Self, ccmpc::experiment::ExperimentError> {
        let v = ccmpc::experiment::VehicleRun::new(s, 0)?;
        Ok(Self {
            agents: s.agents.len(),
            outer_steps,
            estimate_len: v.estimate().len(),
            reference_len: v.reference().len(),
            inner_steps: (s.timing.T_out / s.timing.T_in).round() as usize,
        })
    }
}

/// Whether every number of `values` is finite.
fn finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

/// [`Reason::WrongAgent`] unless `agent` is the key's agent `from` and one
/// of the run's.
fn same_agent(agent: usize, from: Option<usize>, run: &RunShape) -> Result<(), Reason> {
    if from == Some(agent) && agent < run.agents {
        Ok(())
    } else {
        Err(Reason::WrongAgent)
    }
}

impl Estimate {
    /// Checks an estimate that came on the key of agent `from` against
    /// `run`: its agent that one, its step one of the run and at most
    /// `latest` (the newest its sender can have reached), its `x̂` and
    /// reference of the run's lengths, every number finite.
    ///
    /// # Errors
    /// The first [`Reason`] it fails.
    pub fn check(&self, from: Option<usize>, run: &RunShape, latest: usize) -> Result<(), Reason> {
        same_agent(self.agent, from, run)?;
        if self.k >= run.outer_steps || self.k > latest {
            return Err(Reason::WrongStep);
        }
        if self.x_hat.len() != run.estimate_len || self.reference.len() != run.reference_len {
            return Err(Reason::WrongSize);
        }
        if !(finite(&self.x_hat)
            && self.sigma_eps_trace.is_finite()
            && finite(self.reference.iter().flatten()))
        {
            return Err(Reason::NotFinite);
        }
        Ok(())
    }
}

impl Record {
    /// The record's step and agent.
    #[must_use]
    pub fn step_and_agent(&self) -> (usize, usize) {
        match self {
            Self::Step { k, row, .. } => (*k, row.agent),
            Self::Failed { k, agent, .. } => (*k, *agent),
        }
    }

    /// Checks a record that came on the key of agent `from` against `run`:
    /// its agent that one, its step one of the run and not before `first`
    /// (the first step not yet gathered); of a step, the estimates used one
    /// per agent of the run, none newer than the step and its own of the
    /// step, at most [`RunShape::inner_steps`] points and samples, a finite
    /// lag `≥ 0`; a failure of no agent or of this one, at a finite time.
    ///
    /// # Errors
    /// The first [`Reason`] it fails.
    pub fn check(&self, from: Option<usize>, run: &RunShape, first: usize) -> Result<(), Reason> {
        let (k, agent) = self.step_and_agent();
        same_agent(agent, from, run)?;
        if k >= run.outer_steps || k < first {
            return Err(Reason::WrongStep);
        }
        let failure = match self {
            Self::Step {
                path,
                fine,
                used,
                lag,
                failure,
                ..
            } => {
                if used.len() != run.agents
                    || path.len() > run.inner_steps
                    || fine.len() > run.inner_steps
                {
                    return Err(Reason::WrongSize);
                }
                if used[agent] != Some(k) || used.iter().flatten().any(|&u| u > k) {
                    return Err(Reason::WrongStep);
                }
                if !(lag.is_finite() && *lag >= 0.0) {
                    return Err(Reason::NotFinite);
                }
                failure.as_ref()
            }
            Self::Failed { failure, .. } => Some(failure),
        };
        if let Some(f) = failure {
            if f.agent.is_some_and(|a| a != agent) {
                return Err(Reason::WrongAgent);
            }
            if !f.t.is_finite() {
                return Err(Reason::NotFinite);
            }
        }
        Ok(())
    }
}

impl End {
    /// Checks an end that came on the key of agent `from` against `run`:
    /// its agent that one, of the step `asked` (the fleet's [`Stop`]; none
    /// asked yet: every end is refused), a finite position and `α`.
    ///
    /// # Errors
    /// The first [`Reason`] it fails.
    pub fn check(
        &self,
        from: Option<usize>,
        run: &RunShape,
        asked: Option<usize>,
    ) -> Result<(), Reason> {
        same_agent(self.agent, from, run)?;
        if asked != Some(self.after) {
            return Err(Reason::WrongStep);
        }
        if !(finite(&self.position) && self.alpha.is_finite()) {
            return Err(Reason::NotFinite);
        }
        Ok(())
    }
}

impl Stop {
    /// Checks the fleet's word against `run`: a step of the run or its end.
    ///
    /// # Errors
    /// [`Reason::WrongStep`].
    pub fn check(&self, run: &RunShape) -> Result<(), Reason> {
        if self.after <= run.outer_steps {
            Ok(())
        } else {
            Err(Reason::WrongStep)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;

    fn shape() -> RunShape {
        RunShape {
            agents: 4,
            outer_steps: 15,
            estimate_len: 4,
            reference_len: 0,
            inner_steps: 200,
        }
    }

    fn estimate() -> Estimate {
        Estimate {
            agent: 1,
            k: 3,
            x_hat: vec![1.0, 2.0, 0.0, 0.0],
            sigma_eps_trace: 0.5,
            reference: Vec::new(),
        }
    }

    /// The checked decoding reads what `encode` (`bincode::serialize`)
    /// writes, and refuses truncated, trailing, oversized and random bytes.
    #[test]
    fn decoding_is_strict_and_keeps_the_wire_format() {
        let e = estimate();
        let bytes = encode(&e);
        // bincode::serialize's fixed-width integers: 8 bytes for the agent.
        assert_eq!(&bytes[..8], &1u64.to_le_bytes());
        assert_eq!(decode_checked::<Estimate>(&bytes, Kind::Estimate), Ok(e));
        let cut = &bytes[..bytes.len() - 3];
        assert_eq!(
            decode_checked::<Estimate>(cut, Kind::Estimate),
            Err(Reason::Undecodable)
        );
        let mut more = bytes.clone();
        more.push(0);
        assert_eq!(
            decode_checked::<Estimate>(&more, Kind::Estimate),
            Err(Reason::TrailingBytes)
        );
        let big = vec![0u8; Kind::Estimate.limit() + 1];
        assert_eq!(
            decode_checked::<Estimate>(&big, Kind::Estimate),
            Err(Reason::TooLarge)
        );
        // A length of 2^61 elements with a few bytes after it.
        let mut huge = bytes[..16].to_vec();
        huge.extend_from_slice(&(1u64 << 61).to_le_bytes());
        huge.extend_from_slice(&[0; 16]);
        assert_eq!(
            decode_checked::<Estimate>(&huge, Kind::Estimate),
            Err(Reason::Undecodable)
        );
        // A string (a failure's message) claiming more than the limit.
        let mut long = encode(&Stop { after: 1 });
        long.extend_from_slice(&(1u64 << 40).to_le_bytes());
        assert!(decode_checked::<(Stop, String)>(&long, Kind::Record).is_err());
    }

    /// An estimate's agent, step, lengths and numbers against the run.
    #[test]
    fn an_estimate_is_checked_against_the_run() {
        let run = shape();
        let e = estimate();
        assert_eq!(e.check(Some(1), &run, 4), Ok(()));
        assert_eq!(e.check(Some(2), &run, 4), Err(Reason::WrongAgent));
        assert_eq!(e.check(None, &run, 4), Err(Reason::WrongAgent));
        assert_eq!(e.check(Some(1), &run, 2), Err(Reason::WrongStep));
        let far = Estimate {
            k: 1 << 63,
            ..estimate()
        };
        assert_eq!(far.check(Some(1), &run, usize::MAX), Err(Reason::WrongStep));
        let short = Estimate {
            x_hat: vec![0.0; 3],
            ..estimate()
        };
        assert_eq!(short.check(Some(1), &run, 4), Err(Reason::WrongSize));
        let nan = Estimate {
            x_hat: vec![f64::NAN, 0.0, 0.0, 0.0],
            ..estimate()
        };
        assert_eq!(nan.check(Some(1), &run, 4), Err(Reason::NotFinite));
        let other = Estimate {
            agent: 7,
            ..estimate()
        };
        assert_eq!(other.check(Some(7), &run, 4), Err(Reason::WrongAgent));
    }

    /// Records, ends and stops against the run; counts merge.
    #[test]
    fn records_ends_and_stops_are_checked_and_counted() {
        let run = shape();
        let failed = |k, agent, of| Record::Failed {
            k,
            agent,
            failure: crate::WireFailure {
                t: 0.2,
                agent: of,
                message: "x".to_owned(),
            },
        };
        assert_eq!(failed(3, 1, None).check(Some(1), &run, 2), Ok(()));
        assert_eq!(failed(3, 1, Some(1)).check(Some(1), &run, 3), Ok(()));
        assert_eq!(
            failed(3, 1, Some(2)).check(Some(1), &run, 3),
            Err(Reason::WrongAgent)
        );
        assert_eq!(
            failed(3, 1, None).check(Some(0), &run, 0),
            Err(Reason::WrongAgent)
        );
        assert_eq!(
            failed(3, 1, None).check(Some(1), &run, 4),
            Err(Reason::WrongStep)
        );
        assert_eq!(
            failed(15, 1, None).check(Some(1), &run, 0),
            Err(Reason::WrongStep)
        );
        let end = End {
            agent: 2,
            after: 15,
            position: [1.0, 2.0],
            metrics: ccmpc::experiment::AgentMetrics::default(),
            alpha: 3.0,
            rejected: Rejections::default(),
        };
        assert_eq!(end.check(Some(2), &run, Some(15)), Ok(()));
        assert_eq!(end.check(Some(2), &run, None), Err(Reason::WrongStep));
        assert_eq!(end.check(Some(1), &run, Some(15)), Err(Reason::WrongAgent));
        let nan = End {
            position: [f64::NAN, 0.0],
            ..end.clone()
        };
        assert_eq!(nan.check(Some(2), &run, Some(15)), Err(Reason::NotFinite));
        assert_eq!(Stop { after: 15 }.check(&run), Ok(()));
        assert_eq!(Stop { after: 16 }.check(&run), Err(Reason::WrongStep));
        let mut r = Rejections::default();
        r.add(Kind::Estimate, Reason::Undecodable);
        let mut s = Rejections::default();
        s.add_n(Kind::Estimate, Reason::Undecodable, 2);
        s.add(Kind::End, Reason::WrongStep);
        s.add_n(Kind::End, Reason::NotFinite, 0);
        r.merge(&s);
        assert_eq!(r.count(Kind::Estimate, Reason::Undecodable), 3);
        assert_eq!((r.of(Kind::End), r.of(Kind::Record)), (1, 0));
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            r#"{"estimate":{"undecodable":3},"end":{"wrong_step":1}}"#
        );
    }
}
