//! The Zenoh session between the two bridges: explicit TCP endpoints, no scouting, and the
//! pings that measure the link's round trip.

use std::collections::VecDeque;
use std::fmt;
use std::str::FromStr;
use std::time::Duration;

/// Where this bridge meets its peer: one side listens, the other connects.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Endpoint {
    /// Accept the peer on this address (`tcp/HOST:PORT`).
    Listen(String),
    /// Connect to the peer there, retrying for as long as the bridge runs.
    Connect(String),
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Listen(e) => write!(f, "listen {e}"),
            Endpoint::Connect(e) => write!(f, "connect {e}"),
        }
    }
}

/// Why the link could not be set up.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the variants' messages say what they mean
pub enum LinkError {
    #[error("endpoint `{endpoint}`: {why} (expected tcp/HOST:PORT, e.g. tcp/127.0.0.1:7447)")]
    Endpoint { endpoint: String, why: String },
    #[error("give exactly one of --listen and --connect")]
    OneEndpoint,
    #[error("key `{key}` is not a Zenoh key expression without wildcards: {why}")]
    Key { key: String, why: String },
    #[error("Zenoh config key `{key}`: {why}")]
    Config { key: &'static str, why: String },
    #[error("cannot open the Zenoh session ({endpoint}): {why}")]
    Open { endpoint: String, why: String },
    #[error("cannot declare `{key}` on the Zenoh session: {why}")]
    Declare { key: String, why: String },
}

impl Endpoint {
    /// The endpoint of `--listen` / `--connect`, exactly one given, checked: TCP, a host and a
    /// port.
    pub fn from_flags(listen: Option<&str>, connect: Option<&str>) -> Result<Self, LinkError> {
        let (endpoint, make): (&str, fn(String) -> Self) = match (listen, connect) {
            (Some(l), None) => (l, Endpoint::Listen),
            (None, Some(c)) => (c, Endpoint::Connect),
            _ => return Err(LinkError::OneEndpoint),
        };
        let error = |why: &str| LinkError::Endpoint {
            endpoint: endpoint.to_string(),
            why: why.to_string(),
        };
        let Some(address) = endpoint.strip_prefix("tcp/") else {
            return Err(error("only TCP is built in"));
        };
        let Some((host, port)) = address.rsplit_once(':') else {
            return Err(error("no port"));
        };
        if host.is_empty() {
            return Err(error("no host"));
        }
        if port.parse::<u16>().is_err() {
            return Err(error("the port is not a number from 0 to 65535"));
        }
        zenoh::config::EndPoint::from_str(endpoint).map_err(|e| error(&e.to_string()))?;
        Ok(make(endpoint.to_string()))
    }

    fn address(&self) -> &str {
        match self {
            Endpoint::Listen(e) | Endpoint::Connect(e) => e,
        }
    }
}

/// The Zenoh config of a bridge: peer mode, the one endpoint, multicast and gossip scouting
/// off (a bridge never sends to the network beyond its peer), quick reconnection.
pub fn zenoh_config(endpoint: &Endpoint) -> Result<zenoh::Config, LinkError> {
    let mut config = zenoh::Config::default();
    let quoted = serde_json_string(endpoint.address());
    let (listen, connect) = match endpoint {
        Endpoint::Listen(_) => (format!("[{quoted}]"), "[]".to_string()),
        Endpoint::Connect(_) => ("[]".to_string(), format!("[{quoted}]")),
    };
    let settings: [(&'static str, &str); 9] = [
        ("mode", "\"peer\""),
        ("scouting/multicast/enabled", "false"),
        ("scouting/gossip/enabled", "false"),
        ("listen/endpoints", &listen),
        ("connect/endpoints", &connect),
        // A connecting peer retries in the background for ever (Zenoh's peer default),
        // and reconnects after a loss; soon, so that the episode resumes within about a
        // second of the peer's return.
        (
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2.0 }",
        ),
        // A frame (about 320 KB) is several 64 KB batches. Zenoh's defaults (2 batches of
        // queue, 50 ms for a fragmented message to get through) drop every frame once the
        // link is slower than 50 Mbit/s: each is cut off part-sent. Room for one whole frame,
        // and as long as a frame is worth sending (the servo's 0.5 s target age, halved);
        // a newer frame still finds the queue full and is dropped, never queued.
        ("transport/link/tx/queue/size/data", "6"),
        // The kernel's send buffer would otherwise grow to megabytes and queue seconds of
        // frames (and the pings behind them) on a slow link, where Zenoh cannot drop them:
        // 128 KB (Linux doubles it) keeps the back-pressure in Zenoh's queue. It bounds
        // throughput at 256 KB per round trip: 2 Gbit/s at 1 ms, 100 Mbit/s at 20 ms.
        ("transport/link/tcp/so_sndbuf", "131072"),
        (
            "transport/link/tx/queue/congestion_control/drop/max_wait_before_drop_fragments",
            "250000",
        ),
    ];
    for (key, value) in settings {
        config
            .insert_json5(key, value)
            .map_err(|e| LinkError::Config {
                key,
                why: e.to_string(),
            })?;
    }
    Ok(config)
}

/// `text` as a JSON string literal.
fn serde_json_string(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The key root both bridges share (`svm` by default): topics travel as `<key>/<topic>`.
pub fn check_key(key: &str) -> Result<(), LinkError> {
    let error = |why: String| LinkError::Key {
        key: key.to_string(),
        why,
    };
    if key.contains('*') || key.contains('$') {
        return Err(error("wildcards are for subscribers".into()));
    }
    zenoh::key_expr::KeyExpr::try_from(key.to_string())
        .map(|_| ())
        .map_err(|e| error(e.to_string()))
}

/// A ping: who sent it (so that a bridge answers only its peer's) and when, on the sender's
/// clock (the answer carries it back; the peer's clock is never read).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ping {
    /// The sending bridge instance (random per process).
    pub nonce: u64,
    /// When it was sent (ns, the sender's `CLOCK_MONOTONIC`).
    pub sent_ns: u64,
}

impl Ping {
    /// The 16 bytes on the wire.
    pub fn to_bytes(self) -> [u8; 16] {
        let mut b = [0u8; 16];
        b[..8].copy_from_slice(&self.nonce.to_le_bytes());
        b[8..].copy_from_slice(&self.sent_ns.to_le_bytes());
        b
    }

    /// A ping from its bytes (`None` if it is not one).
    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        let b: &[u8; 16] = bytes.try_into().ok()?;
        let (nonce, sent) = b.split_at(8);
        Some(Self {
            nonce: u64::from_le_bytes(nonce.try_into().ok()?),
            sent_ns: u64::from_le_bytes(sent.try_into().ok()?),
        })
    }
}

/// Round trips of the recent pings, and whether the peer still answers.
#[derive(Debug, Default)]
pub struct RoundTrips {
    recent_us: VecDeque<f32>,
    last_answer_ns: Option<u64>,
    /// Answers received.
    pub answers: u64,
}

impl RoundTrips {
    const KEPT: usize = 64;

    /// Records the answer to a ping sent at `sent_ns`, received at `now_ns`.
    pub fn answer(&mut self, sent_ns: u64, now_ns: u64) {
        if self.recent_us.len() == Self::KEPT {
            self.recent_us.pop_front();
        }
        self.recent_us
            .push_back(now_ns.saturating_sub(sent_ns) as f32 * 1e-3);
        self.last_answer_ns = Some(now_ns);
        self.answers += 1;
    }

    /// The newest round trip (µs).
    pub fn last_us(&self) -> Option<f32> {
        self.recent_us.back().copied()
    }

    /// The median of the recent round trips (µs).
    pub fn p50_us(&self) -> Option<f32> {
        let mut v: Vec<f32> = self.recent_us.iter().copied().collect();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied()
    }

    /// Whether the peer answered within `timeout` before `now_ns`.
    pub fn connected(&self, now_ns: u64, timeout: Duration) -> bool {
        self.last_answer_ns
            .is_some_and(|t| now_ns.saturating_sub(t) <= timeout.as_nanos() as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_explicit_tcp_addresses() {
        assert_eq!(
            Endpoint::from_flags(Some("tcp/127.0.0.1:7447"), None).expect("listen"),
            Endpoint::Listen("tcp/127.0.0.1:7447".into())
        );
        assert_eq!(
            Endpoint::from_flags(None, Some("tcp/gpu-box.local:7447")).expect("connect"),
            Endpoint::Connect("tcp/gpu-box.local:7447".into())
        );
        for bad in [
            "udp/127.0.0.1:7447",
            "tcp/127.0.0.1",
            "tcp/:7447",
            "tcp/h:99999",
        ] {
            let e = Endpoint::from_flags(Some(bad), None).expect_err(bad);
            assert!(e.to_string().contains(bad), "{e}");
        }
        assert!(matches!(
            Endpoint::from_flags(None, None),
            Err(LinkError::OneEndpoint)
        ));
        assert!(matches!(
            Endpoint::from_flags(Some("tcp/a:1"), Some("tcp/b:2")),
            Err(LinkError::OneEndpoint)
        ));
    }

    #[test]
    fn the_session_config_never_scouts_and_uses_only_its_endpoint() {
        for endpoint in [
            Endpoint::Listen("tcp/127.0.0.1:7447".into()),
            Endpoint::Connect("tcp/127.0.0.1:7447".into()),
        ] {
            let c = zenoh_config(&endpoint).expect("config");
            let get = |k: &str| c.get_json(k).expect(k);
            assert_eq!(get("scouting/multicast/enabled"), "false");
            assert_eq!(get("scouting/gossip/enabled"), "false");
            assert_eq!(get("mode"), "\"peer\"");
            let (listen, connect) = (get("listen/endpoints"), get("connect/endpoints"));
            // Zenoh's peer default listens on every interface (`tcp/[::]:0`); the bridge
            // listens on its endpoint only, or nowhere.
            assert!(!listen.contains("[::]"), "{listen}");
            match endpoint {
                Endpoint::Listen(_) => {
                    assert!(listen.contains("127.0.0.1:7447"), "{listen}");
                    assert!(!connect.contains("tcp/"), "{connect}");
                }
                Endpoint::Connect(_) => {
                    assert!(connect.contains("127.0.0.1:7447"), "{connect}");
                    assert!(!listen.contains("tcp/"), "{listen}");
                }
            }
        }
    }

    #[test]
    fn round_trips_give_the_median_and_the_peer_goes_silent_after_the_timeout() {
        let mut rt = RoundTrips::default();
        assert!(!rt.connected(0, Duration::from_secs(1)));
        rt.answer(1_000_000, 1_500_000);
        rt.answer(2_000_000, 2_300_000);
        rt.answer(3_000_000, 3_900_000);
        let near = |v: Option<f32>, want: f32| v.is_some_and(|v| (v - want).abs() < 0.01);
        assert!(near(rt.last_us(), 900.0), "{:?}", rt.last_us());
        assert!(near(rt.p50_us(), 500.0), "{:?}", rt.p50_us());
        assert!(rt.connected(3_900_000 + 999_000_000, Duration::from_secs(1)));
        assert!(!rt.connected(3_900_000 + 1_001_000_000, Duration::from_secs(1)));
        let p = Ping {
            nonce: 7,
            sent_ns: 99,
        };
        assert_eq!(Ping::from_bytes(&p.to_bytes()), Some(p));
        assert_eq!(Ping::from_bytes(b"short"), None);
        assert!(check_key("svm").is_ok());
        assert!(check_key("site/robot-2").is_ok());
        assert!(check_key("svm/*").is_err());
        assert!(check_key("").is_err());
    }
}
