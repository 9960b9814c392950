//! The Zenoh configurations: TCP on the loopback interface only, every
//! endpoint explicit, no multicast scouting.

use crate::Error;

/// The Zenoh configuration of an agent: a peer that connects to the `fleet`
/// process at `endpoint` (`tcp/127.0.0.1:PORT`), listens on a port of
/// `127.0.0.1` the system chooses, and does not scout by multicast: the
/// peers learn of each other by gossip through the `fleet` process and
/// connect directly. (Listening nowhere, a peer is not routed to by the
/// router; measured: no estimate reached another agent.)
///
/// # Errors
/// [`Error::Zenoh`] if Zenoh refuses the configuration.
pub fn agent_config(endpoint: &str) -> Result<zenoh::Config, Error> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""peer""#).map_err(Error::zenoh)?;
    c.insert_json5("connect/endpoints", &format!(r#"["{endpoint}"]"#))
        .map_err(Error::zenoh)?;
    c.insert_json5("listen/endpoints", r#"["tcp/127.0.0.1:0"]"#)
        .map_err(Error::zenoh)?;
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(Error::zenoh)?;
    Ok(c)
}

/// The Zenoh configuration of the `fleet` process: a router that listens
/// on `endpoint` (`tcp/127.0.0.1:PORT`), connects nowhere, and does not
/// scout by multicast.
///
/// # Errors
/// [`Error::Zenoh`] if Zenoh refuses the configuration.
pub fn fleet_config(endpoint: &str) -> Result<zenoh::Config, Error> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""router""#)
        .map_err(Error::zenoh)?;
    c.insert_json5("listen/endpoints", &format!(r#"["{endpoint}"]"#))
        .map_err(Error::zenoh)?;
    c.insert_json5("connect/endpoints", "[]")
        .map_err(Error::zenoh)?;
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(Error::zenoh)?;
    Ok(c)
}
