//! The Zenoh configurations: TCP on the loopback interface only, every
//! endpoint explicit, no multicast scouting, no message over
//! [`MAX_ZENOH_MESSAGE`]; and the subscribers' size filter
//! ([`limited`]).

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

/// The Zenoh configuration of an agent: a peer that connects to the `fleet`
/// process at `endpoint` (`tcp/127.0.0.1:PORT`), listens on a port of
/// `127.0.0.1` the system chooses, and does not scout by multicast: the
/// peers learn of each other by gossip through the `fleet` process and
/// connect directly; nothing over [`MAX_ZENOH_MESSAGE`] is reassembled.
/// (Listening nowhere, a peer is not routed to by the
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
    common(&mut c)?;
    Ok(c)
}

/// The Zenoh configuration of the `fleet` process: a router that listens
/// on `endpoint` (`tcp/127.0.0.1:PORT`), connects nowhere, does not
/// scout by multicast, and reassembles nothing over [`MAX_ZENOH_MESSAGE`].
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
    common(&mut c)?;
    Ok(c)
}
