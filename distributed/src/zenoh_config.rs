//! The Zenoh configurations: TCP on the loopback interface only, every
//! endpoint explicit, no multicast scouting, no message over
//! [`MAX_ZENOH_MESSAGE`], the agents admitted by user name and password
//! ([`Credentials`]) and each allowed its own keys only
//! ([`access_rules`]); and the subscribers' size filter ([`limited`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use zenoh::handlers::{Callback, IntoHandler};
use zenoh::sample::Sample;

use crate::Error;

/// The largest message a session of this crate reassembles, bytes (Zenoh's
/// `transport/link/rx/max_message_size`, 1 GiB by default): twice the
/// largest payload of this crate ([`crate::Kind::limit`]). Zenoh drops a
/// larger one before any subscriber sees it (uncounted).
pub const MAX_ZENOH_MESSAGE: usize = 2 << 20;

/// The settings both configurations share: no multicast scouting, and
/// nothing larger than [`MAX_ZENOH_MESSAGE`] reassembled.
fn common(c: &mut zenoh::Config) -> Result<(), Error> {
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(Error::zenoh)?;
    c.insert_json5(
        "transport/link/rx/max_message_size",
        &MAX_ZENOH_MESSAGE.to_string(),
    )
    .map_err(Error::zenoh)
}

/// A subscriber's `handler` behind a size filter: a sample whose payload
/// is longer than `limit` bytes is counted in `refused` and dropped on
/// Zenoh's receiving thread, so that the handler's queue holds only
/// samples of at most `limit` bytes. For
/// `declare_subscriber(…).with(limited(…))`.
pub fn limited<H: IntoHandler<Sample>>(
    handler: H,
    limit: usize,
    refused: Arc<AtomicU64>,
) -> (Callback<Sample>, H::Handler) {
    let (inner, handler) = handler.into_handler();
    let callback = Callback::from(move |sample: Sample| {
        if sample.payload().len() > limit {
            refused.fetch_add(1, Ordering::Relaxed);
        } else {
            inner.call(sample);
        }
    });
    (callback, handler)
}

/// The environment variable that carries an agent's [`Credentials`] from
/// the `fleet` process to the agent (`USER:PASSWORD`): not on the command
/// line, which every user of the machine can read (`ps`); a process's
/// environment is readable by its own user only
/// (`/proc/PID/environ` has mode 0400).
pub const CREDENTIALS_ENV: &str = "CCMPC_FLEET_CREDENTIALS";

/// The Zenoh user name of agent `i` (`agent-3`), which the router's access
/// control rules name ([`fleet_config`]).
#[must_use]
pub fn user_of(i: usize) -> String {
    format!("agent-{i}")
}

/// One agent's Zenoh user name and password, made by the `fleet` process
/// for one run ([`Credentials::generate`]) and proved to the router by
/// Zenoh's user/password authentication: the password never crosses the
/// link, the router sends a nonce and the agent answers with its HMAC.
/// `Debug` shows the user only.
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    /// The user name ([`user_of`] for an agent).
    pub user: String,
    /// The password: 64 hexadecimal digits (256 bits).
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("user", &self.user)
            .field("password", &"…")
            .finish()
    }
}

impl Credentials {
    /// Agent `i`'s credentials for a new run: its [`user_of`] and 256
    /// random bits from `rng`. The `fleet` process draws them from
    /// [`rand::rng`] (ChaCha12 seeded by the operating system): they are
    /// secrets, not part of the simulated experiment, whose draws all come
    /// from the scenario's seed.
    pub fn generate(i: usize, rng: &mut impl rand::CryptoRng) -> Self {
        let mut bytes = [0u8; 32];
        rng.fill_bytes(&mut bytes);
        Self {
            user: user_of(i),
            password: bytes.iter().map(|b| format!("{b:02x}")).collect(),
        }
    }

    /// The text of [`CREDENTIALS_ENV`]: `USER:PASSWORD`.
    #[must_use]
    pub fn to_env(&self) -> String {
        format!("{}:{}", self.user, self.password)
    }

    /// The credentials in a [`CREDENTIALS_ENV`] text.
    ///
    /// # Errors
    /// [`Error::Other`] for a text that is not `USER:PASSWORD` with both
    /// parts non-empty and free of `:` and white space (the form of Zenoh's
    /// dictionary file).
    pub fn from_env_text(text: &str) -> Result<Self, Error> {
        let (user, password) = text.split_once(':').unwrap_or((text, ""));
        let valid = |part: &str| {
            !part.is_empty() && !part.contains(':') && !part.chars().any(char::is_whitespace)
        };
        if !valid(user) || !valid(password) {
            return Err(Error::Other(format!(
                "{CREDENTIALS_ENV}: expected USER:PASSWORD, both non-empty, without `:` or \
                 white space in either"
            )));
        }
        Ok(Self {
            user: user.to_owned(),
            password: password.to_owned(),
        })
    }

    /// This process's credentials, from [`CREDENTIALS_ENV`].
    ///
    /// # Errors
    /// [`Error::Other`] if the variable is not set (an agent is started by
    /// the `fleet` process, which sets it) or is not valid
    /// ([`Credentials::from_env_text`]).
    pub fn from_env() -> Result<Self, Error> {
        let text = std::env::var(CREDENTIALS_ENV).map_err(|_| {
            Error::Other(format!(
                "{CREDENTIALS_ENV} is not set: an agent is started by the `fleet` binary, \
                 which gives it its credentials there"
            ))
        })?;
        Self::from_env_text(&text)
    }
}

/// The Zenoh configuration of an agent: a client of the `fleet` process's
/// router at `endpoint` (`tcp/127.0.0.1:PORT`), which authenticates with
/// `credentials`, listens nowhere and does not scout by multicast: every
/// message goes through the router, which checks what each agent may
/// publish ([`fleet_config`]); nothing over [`MAX_ZENOH_MESSAGE`] is
/// reassembled.
///
/// # Errors
/// [`Error::Zenoh`] if Zenoh refuses the configuration.
pub fn agent_config(endpoint: &str, credentials: &Credentials) -> Result<zenoh::Config, Error> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""client""#)
        .map_err(Error::zenoh)?;
    c.insert_json5("connect/endpoints", &format!(r#"["{endpoint}"]"#))
        .map_err(Error::zenoh)?;
    c.insert_json5("listen/endpoints", "[]")
        .map_err(Error::zenoh)?;
    c.insert_json5(
        "transport/auth/usrpwd/user",
        &json_string(&credentials.user),
    )
    .map_err(Error::zenoh)?;
    c.insert_json5(
        "transport/auth/usrpwd/password",
        &json_string(&credentials.password),
    )
    .map_err(Error::zenoh)?;
    common(&mut c)?;
    Ok(c)
}

/// `text` as a JSON string.
fn json_string(text: &str) -> String {
    serde_json::Value::String(text.to_owned()).to_string()
}

/// The Zenoh configuration of the `fleet` process: a router that listens
/// on `endpoint` (`tcp/127.0.0.1:PORT`), connects nowhere, does not
/// scout by multicast, reassembles nothing over [`MAX_ZENOH_MESSAGE`],
/// admits only the users of the user/password file `dictionary`
/// (`USER:PASSWORD` lines, [`Credentials::to_env`]; Zenoh reads it when
/// the session opens) and applies [`access_rules`] for the fleet `name` of
/// `agents` agents.
///
/// # Errors
/// [`Error::Zenoh`] if Zenoh refuses the configuration.
pub fn fleet_config(
    endpoint: &str,
    name: &str,
    agents: usize,
    dictionary: &std::path::Path,
) -> Result<zenoh::Config, Error> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""router""#)
        .map_err(Error::zenoh)?;
    c.insert_json5("listen/endpoints", &format!(r#"["{endpoint}"]"#))
        .map_err(Error::zenoh)?;
    c.insert_json5("connect/endpoints", "[]")
        .map_err(Error::zenoh)?;
    let dictionary = dictionary
        .to_str()
        .ok_or_else(|| Error::Other(format!("{}: not UTF-8", dictionary.display())))?;
    c.insert_json5(
        "transport/auth/usrpwd/dictionary_file",
        &json_string(dictionary),
    )
    .map_err(Error::zenoh)?;
    c.insert_json5("access_control", &access_rules(name, agents).to_string())
        .map_err(Error::zenoh)?;
    common(&mut c)?;
    Ok(c)
}

/// Every kind of message Zenoh's access control knows.
const EVERY_MESSAGE: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// The router's access control (Zenoh's `access_control` section) for
/// the fleet `name` of `agents` agents, default deny: every admitted agent
/// may subscribe to, and ask the liveliness of, the fleet's keys
/// (`ccmpc/NAME/**`) and is sent everything under them; agent `i`
/// ([`user_of`]) may publish and hold a liveliness token under its own
/// keys `ccmpc/NAME/agent/i/**` only. Nothing under another agent's keys,
/// the fleet's `start` and `stop`, or the fleet's token, and nothing
/// outside the fleet's keys, passes from an agent. The fleet's own
/// session is in the router's process and is not filtered.
#[must_use]
pub fn access_rules(name: &str, agents: usize) -> serde_json::Value {
    use serde_json::json;
    let fleet = format!("ccmpc/{name}/**");
    let mut rules = vec![
        json!({"id": "sent", "messages": EVERY_MESSAGE, "flows": ["egress"],
               "permission": "allow", "key_exprs": [fleet]}),
        json!({"id": "read",
               "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
               "flows": ["ingress"], "permission": "allow", "key_exprs": [fleet]}),
    ];
    let mut subjects =
        vec![json!({"id": "agents", "usernames": (0..agents).map(user_of).collect::<Vec<_>>()})];
    let mut policies = vec![json!({"rules": ["sent", "read"], "subjects": ["agents"]})];
    for i in 0..agents {
        let user = user_of(i);
        rules.push(
            json!({"id": format!("own-{i}"), "messages": ["put", "liveliness_token"],
                          "flows": ["ingress"], "permission": "allow",
                          "key_exprs": [format!("ccmpc/{name}/agent/{i}/**")]}),
        );
        subjects.push(json!({"id": user, "usernames": [user]}));
        policies.push(json!({"rules": [format!("own-{i}")], "subjects": [user_of(i)]}));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    // The credentials' text: made, read back, and every malformed form
    // refused with the variable named; the password never in `Debug`.
    #[test]
    fn credentials_are_made_read_and_refused_when_malformed() {
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(1);
        let c = Credentials::generate(3, &mut rng);
        assert_eq!(c.user, "agent-3");
        assert_eq!(c.password.len(), 64);
        assert!(c.password.chars().all(|ch| ch.is_ascii_hexdigit()));
        assert_ne!(Credentials::generate(3, &mut rng).password, c.password);
        assert_eq!(Credentials::from_env_text(&c.to_env()).unwrap(), c);
        assert!(!format!("{c:?}").contains(&c.password), "{c:?}");
        for bad in [
            "",
            "agent-3",
            "agent-3:",
            ":pw",
            "agent-3:p:w",
            "agent 3:pw",
            "a:p w",
        ] {
            let e = Credentials::from_env_text(bad).unwrap_err().to_string();
            assert_eq!(
                e,
                "CCMPC_FLEET_CREDENTIALS: expected USER:PASSWORD, both non-empty, without `:` \
                 or white space in either",
                "{bad:?}"
            );
        }
    }

    // By hand: agent i publishes under its own keys only, every agent reads
    // the fleet's keys, and Zenoh takes the section as it is.
    #[test]
    fn each_agent_is_allowed_its_own_keys_only() {
        let rules = access_rules("f", 3);
        assert_eq!(rules["default_permission"], "deny");
        assert_eq!(rules["enabled"], true);
        let own: Vec<(&str, &str)> = rules["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["flows"] == serde_json::json!(["ingress"]))
            .filter(|r| r["messages"].as_array().unwrap().iter().any(|m| m == "put"))
            .map(|r| {
                (
                    r["id"].as_str().unwrap(),
                    r["key_exprs"][0].as_str().unwrap(),
                )
            })
            .collect();
        assert_eq!(
            own,
            [
                ("own-0", "ccmpc/f/agent/0/**"),
                ("own-1", "ccmpc/f/agent/1/**"),
                ("own-2", "ccmpc/f/agent/2/**")
            ]
        );
        let policies: Vec<String> = rules["policies"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| format!("{} {}", p["rules"], p["subjects"]))
            .collect();
        assert_eq!(
            policies,
            [
                r#"["sent","read"] ["agents"]"#,
                r#"["own-0"] ["agent-0"]"#,
                r#"["own-1"] ["agent-1"]"#,
                r#"["own-2"] ["agent-2"]"#
            ]
        );
        assert_eq!(
            rules["subjects"][0]["usernames"],
            serde_json::json!(["agent-0", "agent-1", "agent-2"])
        );
        fleet_config(
            "tcp/127.0.0.1:7447",
            "f",
            3,
            std::path::Path::new("/nonexistent"),
        )
        .unwrap();
    }
}
