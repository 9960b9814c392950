//! The scenario both binaries run: the library's scenario file with this
//! crate's `[network]` section.

use crate::{Error, Network};

/// The scenario both binaries run, from the file `path`, with `duration`
/// (s), if given, in place of its `timing.duration`, and its `[network]`
/// section (absent: [`Network::default`], lockstep). A file that has only
/// a `[network]` section is the §4.4 scenario with that network.
///
/// # Errors
/// [`Error::Other`] with the loader's message for a file that cannot be
/// read or is not a valid scenario, and [`Network::validate`]'s for a bad
/// `[network]` section.
pub fn scenario(
    path: &std::path::Path,
    duration: Option<f64>,
) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
    scenario_with_grid(path, duration, None)
}

/// [`scenario`], then, if `grid` is `Some(k)`, its region and agents
/// replaced by `k × k` agents on a jittered 10 m grid
/// ([`ccmpc::experiment::Scenario::with_grid`], the scenario's seed), as
/// `four_uav --grid K` does.
///
/// # Errors
/// As [`scenario`], and [`Error::Other`] naming `--grid` for a `k` that
/// `with_grid` refuses or whose `k²` agents are more than
/// [`MAX_FLEET_AGENTS`] (refused before the grid is made), or naming the
/// file for a scenario of more agents than that.
pub fn scenario_with_grid(
    path: &std::path::Path,
    duration: Option<f64>,
    grid: Option<usize>,
) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
    let (s, network) = scenario_file(path, duration)?;
    let s = match grid {
        None => s,
        Some(k) => {
            if k.checked_mul(k).is_none_or(|n| n > MAX_FLEET_AGENTS) {
                return Err(Error::Other(format!(
                    "--grid {k}: expected at most {MAX_FLEET_AGENTS} agents in all ({} per \
                     side): one process each on this machine",
                    MAX_FLEET_AGENTS.isqrt()
                )));
            }
            let seed = s.noise.seed;
            s.with_grid(k, seed)
                .map_err(|e| Error::Other(format!("--grid {k}: {e}")))?
        }
    };
    if s.agents.len() > MAX_FLEET_AGENTS {
        return Err(Error::Other(format!(
            "{}: {} agents, expected at most {MAX_FLEET_AGENTS}: one process each on this \
             machine",
            path.display(),
            s.agents.len()
        )));
    }
    Ok((s, network))
}

/// The most agents a distributed run starts, one process each, on one
/// machine: what it protects is the machine (each agent is a process with
/// its Zenoh client and runtime threads, 12 MiB resident in the test
/// profile, and the router serves every one); the largest fleet measured
/// here is twelve agents.
pub const MAX_FLEET_AGENTS: usize = 256;

fn scenario_file(
    path: &std::path::Path,
    duration: Option<f64>,
) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
    let shown = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    let mut table: toml::Table =
        toml::from_str(&text).map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    let (mut s, network) = match table.remove("network") {
        // The library's loader, on the file itself: its messages keep
        // their lines and columns.
        None => (
            ccmpc::experiment::load_scenario(path)
                .map_err(|e| Error::Other(ccmpc::experiment::error_chain(&e)))?,
            Network::default(),
        ),
        Some(section) => {
            let network: Network = section
                .try_into()
                .map_err(|e| Error::Other(format!("{shown}: [network]: {e}")))?;
            // A file of only `[network]` is §4.4 with that network (the
            // library refuses an empty scenario, as a mistake).
            let s = if table.is_empty() {
                ccmpc::experiment::Scenario::default()
            } else {
                let rest = toml::to_string(&table).map_err(|e| Error::Other(e.to_string()))?;
                ccmpc::experiment::Scenario::from_toml(&rest).map_err(|e| {
                    Error::Other(format!("{shown} (its [network] section aside): {e}"))
                })?
            };
            (s, network)
        }
    };
    if let Some(d) = duration {
        s.timing.duration = d;
        s.validate()
            .map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    }
    network
        .validate(s.timing.T_out)
        .map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    Ok((s, network))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mode;

    /// [`scenario`] of a file holding `text`, in a scratch folder of its
    /// own (removed on drop, also when the test fails).
    fn network(text: &str) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
        let dir = tempfile::Builder::new()
            .prefix("ccmpc-network-")
            .tempdir()
            .unwrap();
        let file = dir.path().join("scenario.toml");
        std::fs::write(&file, text).unwrap();
        scenario(&file, None)
    }

    /// The `[network]` section: read beside the library's scenario, every
    /// bad value refused by name, value and what it must be.
    #[test]
    fn the_network_section_is_read_and_checked() {
        let (s, n) = network("[timing]\nduration = 2.0\n").unwrap();
        assert_eq!((s.timing.duration, n), (2.0, Network::default()));
        let (s, n) = network("[network]\nmode = \"deadline\"\n").unwrap();
        assert_eq!(
            (s, n.mode),
            (ccmpc::experiment::Scenario::default(), Mode::Deadline)
        );
        let (s, n) = network(
            "[timing]\nduration = 2.0\n[network]\nmode = \"deadline\"\nlatency = 0.02\n\
             jitter = 0.01\nloss = 0.1\nseed = 3\n",
        )
        .unwrap();
        assert_eq!(s.timing.duration, 2.0);
        assert_eq!(
            (n.mode, n.latency, n.jitter, n.loss, n.seed, n.deadline),
            (Mode::Deadline, 0.02, 0.01, 0.1, 3, 0.05)
        );
        for (section, expected) in [
            ("deadline = 0.2", "[network] deadline = 0.2: expected a time in (0, T_out = 0.2) s"),
            ("deadline = 0.0", "[network] deadline = 0: expected a time in (0, T_out = 0.2) s"),
            ("latency = -0.1", "[network] latency = -0.1: expected a finite time ≥ 0 s"),
            ("latency = 0.01\njitter = 0.02", "[network] jitter = 0.02: expected a time in [0, latency = 0.01] s (the delay latency ± jitter is never negative)"),
            ("loss = 1.5", "[network] loss = 1.5: expected a probability in [0, 1]"),
            ("time_scale = 0.0", "[network] time_scale = 0: expected a factor in (0, 1000]"),
            ("time_scale = 1e20", "[network] time_scale = 1e20: expected a factor in (0, 1000]"),
            ("deadline = 0.30000000000000004", "[network] deadline = 0.3: expected a time in (0, T_out = 0.2) s"),
        ] {
            let e = network(&format!("[network]\nmode = \"deadline\"\n{section}\n")).unwrap_err();
            assert!(e.to_string().ends_with(expected), "{e}");
        }
        let e = network("[network]\nloss = 0.1\n").unwrap_err();
        assert!(e.to_string().contains("need mode = \"deadline\""), "{e}");
        let e = network("[network]\nmode = \"deadlin\"\n").unwrap_err();
        assert!(
            e.to_string()
                .contains("[network]: unknown variant `deadlin`"),
            "{e}"
        );
        let e = network("[network]\nlatncy = 0.1\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `latncy`"), "{e}");
        // The rest of the file is still the library's scenario.
        let e = network("[network]\nmode = \"deadline\"\n[timing]\nduraton = 1.0\n").unwrap_err();
        assert!(
            e.to_string().contains("(its [network] section aside)"),
            "{e}"
        );
        assert!(e.to_string().contains("duraton"), "{e}");
    }

    /// A fleet of more than [`MAX_FLEET_AGENTS`] processes is refused
    /// before anything is made: by `--grid` (17² = 289; 2³² squared
    /// overflows) and in a file (257 agents); 16² = 256 is taken.
    #[test]
    fn fleets_beyond_the_process_limit_are_refused() {
        let paper =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper.toml");
        for (k, expected) in [
            (17, "--grid 17: expected at most 256 agents in all (16 per side): one process each on this machine"),
            (1 << 32, "--grid 4294967296: expected at most 256 agents in all (16 per side): one process each on this machine"),
        ] {
            let e = scenario_with_grid(&paper, None, Some(k)).unwrap_err();
            assert_eq!(e.to_string(), expected);
        }
        let (s, _) = scenario_with_grid(&paper, None, Some(16)).unwrap();
        assert_eq!(s.agents.len(), 256);
        let mut text = String::new();
        for i in 0..257 {
            let (x, y) = (f64::from(i % 16) - 7.5, f64::from(i / 16) * 0.5 - 4.0);
            text.push_str(&format!("[[agents]]\nposition = [{x}, {y}]\n"));
        }
        let e = network(&text).unwrap_err().to_string();
        assert!(
            e.ends_with(
                "scenario.toml: 257 agents, expected at most 256: one process each on this machine"
            ),
            "{e}"
        );
    }

    /// An empty file (or one of comments only) is refused with the
    /// library's reason, not its name alone.
    #[test]
    fn an_empty_file_is_refused_with_its_reason() {
        for text in ["", "# nothing\n"] {
            let e = network(text).unwrap_err().to_string();
            assert!(
                e.ends_with(
                    "scenario.toml: the scenario sets no field (the file is empty or only \
                     comments); to run §4.4 as it is, use scenarios/paper.toml"
                ),
                "{e}"
            );
        }
    }

    /// The shipped `scenarios/paper_deadline.toml`: §4.4 but for its name,
    /// in `deadline` mode.
    #[test]
    fn the_shipped_deadline_scenario_is_section_4_4_over_a_network() {
        let file =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper_deadline.toml");
        let (s, n) = scenario(&file, None).unwrap();
        let paper = ccmpc::experiment::Scenario::default();
        assert_eq!(s.name, "paper-4.4-deadline");
        assert_eq!(
            ccmpc::experiment::Scenario {
                name: paper.name.clone(),
                ..s
            },
            paper
        );
        assert_eq!(
            (
                n.mode,
                n.deadline,
                n.latency,
                n.jitter,
                n.loss,
                n.time_scale
            ),
            (Mode::Deadline, 0.05, 0.02, 0.01, 0.1, 1.0)
        );
    }
}
