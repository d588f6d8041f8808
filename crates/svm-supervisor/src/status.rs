//! `svm status`: what every stage's heartbeat says.

use std::time::{Duration, Instant};

use serde::Serialize;
use shm_types::{BridgeLink, StageHealth, BRIDGE_RECEIVE};
use svm_stage::Stage;

use crate::STAGES;

/// One stage's line of `svm status --json`.
#[derive(Clone, Debug, Serialize)]
pub struct StageStatus {
    /// The stage's name.
    pub name: String,
    /// Its backend.
    pub backend: String,
    /// The heartbeating instance's process.
    pub pid: u32,
    /// What its heartbeat says (`running`, `standby`, …), or `no heartbeat`.
    pub state: String,
    /// Restarts by the supervisor since the pipeline came up (from the supervisor's answer;
    /// 0 when no supervisor answered).
    pub restarts: u32,
    /// The supervisor's view: running, restarting, failed or stopped (`None`: no answer).
    pub supervision: Option<String>,
    /// The stage's newest supervision event.
    pub last_event: Option<String>,
    /// Items processed per second over the observation window.
    pub rate_hz: f64,
    /// Median processing time (µs).
    pub processing_p50_us: f32,
    /// 99th percentile (µs).
    pub processing_p99_us: f32,
    /// Items dropped.
    pub dropped: u64,
    /// The bridge stage whose link the heartbeat came over: the stage runs on the other host
    /// (`None`: on this one).
    pub remote_via: Option<String>,
}

/// One topic of a bridge's link, as `svm status` shows it.
#[derive(Clone, Debug, Serialize)]
pub struct BridgeTopicStatus {
    /// The topic (`inpainter/frame`).
    pub topic: String,
    /// `send` or `receive`.
    pub direction: String,
    /// Messages that crossed.
    pub messages: u64,
    /// Mean bytes per message on the wire.
    pub bytes_per_message: f64,
    /// Messages dropped for newer ones.
    pub dropped: u64,
    /// Received messages refused as malformed.
    pub refused: u64,
    /// Median encode (send) or decode (receive) time (µs).
    pub codec_p50_us: f32,
}

/// A bridge stage's link to the other host.
#[derive(Clone, Debug, Serialize)]
pub struct LinkStatus {
    /// The bridge stage.
    pub stage: String,
    /// `listen tcp/…` or `connect tcp/…`.
    pub endpoint: String,
    /// Whether the peer bridge answers its pings.
    pub connected: bool,
    /// The newest ping's round trip (ms).
    pub rtt_last_ms: f64,
    /// Median round trip of the recent pings (ms).
    pub rtt_p50_ms: f64,
    /// Every topic it carries.
    pub topics: Vec<BridgeTopicStatus>,
}

impl LinkStatus {
    fn of(link: &BridgeLink) -> Self {
        let n = (link.topic_count as usize).min(link.topics.len());
        Self {
            stage: link.stage.as_str().to_string(),
            endpoint: link.endpoint.as_str().to_string(),
            connected: link.connected == 1,
            rtt_last_ms: f64::from(link.rtt_last_us) * 1e-3,
            rtt_p50_ms: f64::from(link.rtt_p50_us) * 1e-3,
            topics: link.topics[..n]
                .iter()
                .map(|t| BridgeTopicStatus {
                    topic: t.name.as_str().to_string(),
                    direction: if t.direction == BRIDGE_RECEIVE {
                        "receive"
                    } else {
                        "send"
                    }
                    .into(),
                    messages: t.messages,
                    bytes_per_message: t.wire_bytes as f64 / t.messages.max(1) as f64,
                    dropped: t.dropped,
                    refused: t.refused,
                    codec_p50_us: t.codec_p50_us,
                })
                .collect(),
        }
    }

    /// The stages whose heartbeats this link receives: they run on the other host.
    pub fn remote_stages(&self) -> impl Iterator<Item = &str> {
        self.topics
            .iter()
            .filter(|t| t.direction == "receive")
            .filter_map(|t| t.topic.strip_suffix("/health"))
    }
}

/// What `svm status` observed: every stage's heartbeat, and the links of the bridge stages.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Observed {
    /// One entry per stage that sent heartbeats.
    pub stages: Vec<StageStatus>,
    /// One entry per bridge that reported its link.
    pub links: Vec<LinkStatus>,
}

/// Fills in what the supervisor says of each stage, and adds the stages it knows that sent
/// no heartbeat (down, restarting).
pub fn merge(stages: &mut Vec<StageStatus>, supervised: &[crate::StageReport]) {
    for r in supervised {
        match stages.iter_mut().find(|s| s.name == r.name) {
            Some(s) => {
                s.restarts = r.restarts;
                s.supervision = Some(r.state.to_string());
                s.last_event = Some(r.last_event.clone());
            }
            None => stages.push(StageStatus {
                name: r.name.clone(),
                backend: r.backend.clone(),
                pid: r.pid,
                state: "no heartbeat".into(),
                restarts: r.restarts,
                supervision: Some(r.state.to_string()),
                last_event: Some(r.last_event.clone()),
                rate_hz: 0.0,
                processing_p50_us: 0.0,
                processing_p99_us: 0.0,
                dropped: 0,
                remote_via: None,
            }),
        }
    }
}

/// Listens to the heartbeats of a pipeline for `window` and summarises them (the newest
/// instance of each stage: during a hot swap, the one that publishes), with the link of each
/// bridge stage; a stage whose heartbeat came over a bridge is marked remote.
pub fn observe(
    endpoint: &svm_stage::StageArgs,
    window: Duration,
) -> Result<Observed, svm_stage::StageError> {
    let observer = Stage::start(endpoint.config("status", "svm"))?;
    let names = observer.names().clone();
    let inputs = STAGES
        .iter()
        .map(|s| {
            observer
                .input::<StageHealth>(&names.health(s))
                .map(|i| (s.to_string(), i))
        })
        .collect::<Result<Vec<_>, _>>()?;
    // Only a stage named `bridge` reports a link (the supervisor's stage names are fixed).
    let link_input = observer.input::<BridgeLink>(&names.bridge_link("bridge"))?;
    let mut link: Option<BridgeLink> = None;
    let mut first: Vec<Option<StageHealth>> = vec![None; inputs.len()];
    let mut last: Vec<Option<StageHealth>> = vec![None; inputs.len()];
    let start = Instant::now();
    while start.elapsed() < window {
        for (i, (_, input)) in inputs.iter().enumerate() {
            input.drain(|h| {
                // Two instances heartbeat during a swap: follow the publishing one.
                if h.state == shm_types::StageState::Standby.code() && last[i].is_some() {
                    return;
                }
                if first[i].is_none_or(|f| f.pid != h.pid) {
                    first[i] = Some(*h);
                }
                last[i] = Some(*h);
            })?;
        }
        link_input.drain(|l| link = Some(*l))?;
        std::thread::sleep(Duration::from_millis(50));
    }
    let links: Vec<LinkStatus> = link.iter().map(LinkStatus::of).collect();
    let link_of = |stage: &str| links.iter().find(|l| l.remote_stages().any(|s| s == stage));
    let stages = inputs
        .iter()
        .enumerate()
        .filter_map(|(i, (name, _))| {
            let l = last[i]?;
            let f = first[i].unwrap_or(l);
            let dt = (l.stamp_ns.saturating_sub(f.stamp_ns)) as f64 * 1e-9;
            let rate = if dt > 0.0 {
                (l.processed - f.processed) as f64 / dt
            } else {
                0.0
            };
            let link = link_of(name);
            // A remote stage's last heartbeat stays in the topic's history after its link
            // went down: it says nothing of the stage now.
            let state = match link {
                Some(link) if !link.connected => "unreachable".to_string(),
                _ => shm_types::StageState::try_from(l.state)
                    .map_or_else(|e| e.to_string(), |s| s.to_string()),
            };
            Some(StageStatus {
                name: name.clone(),
                backend: l.backend.as_str().to_string(),
                pid: l.pid,
                state,
                restarts: 0,
                supervision: None,
                last_event: None,
                rate_hz: rate,
                processing_p50_us: l.processing_p50_us,
                processing_p99_us: l.processing_p99_us,
                dropped: l.dropped,
                remote_via: link.map(|l| l.stage.clone()),
            })
        })
        .collect();
    Ok(Observed { stages, links })
}

/// The table `svm status` prints: one line per stage (the supervisor's state where it is not
/// `running`; `remote` for a stage on the other host), then each bridge's link, then the
/// stages' last supervision events other than their start.
pub fn table(observed: &Observed) -> String {
    let stages = &observed.stages;
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<11} {:<14} {:>8} {:<11} {:>8} {:>8} {:>9} {:>9} {:>8}",
        "stage", "backend", "pid", "state", "restarts", "rate Hz", "p50 µs", "p99 µs", "dropped"
    );
    for s in stages {
        let state = match (&s.supervision, &s.remote_via) {
            (Some(sup), _) if sup != "running" => sup.clone(),
            (_, Some(_)) => format!("{} (remote)", s.state),
            _ => s.state.clone(),
        };
        let _ = writeln!(
            out,
            "{:<11} {:<14} {:>8} {:<11} {:>8} {:>8.1} {:>9.0} {:>9.0} {:>8}",
            s.name,
            s.backend,
            s.pid,
            state,
            s.restarts,
            s.rate_hz,
            s.processing_p50_us,
            s.processing_p99_us,
            s.dropped
        );
    }
    for l in &observed.links {
        let _ = writeln!(
            out,
            "link of `{}` ({}): {}, round trip {:.2} ms (median {:.2} ms)",
            l.stage,
            l.endpoint,
            if l.connected {
                "peer answers"
            } else {
                "PEER SILENT"
            },
            l.rtt_last_ms,
            l.rtt_p50_ms
        );
        for t in &l.topics {
            let _ = writeln!(
                out,
                "  {:<8} {:<18} {:>8} msgs {:>9.0} B/msg {:>6} dropped {:>4} refused {:>7.0} µs codec",
                t.direction,
                t.topic,
                t.messages,
                t.bytes_per_message,
                t.dropped,
                t.refused,
                t.codec_p50_us
            );
        }
    }
    let events: Vec<&String> = stages
        .iter()
        .filter_map(|s| s.last_event.as_ref())
        .filter(|e| !e.is_empty() && !e.contains(": started `"))
        .collect();
    if !events.is_empty() {
        let _ = writeln!(out, "last supervision events:");
        for e in events {
            let _ = writeln!(out, "  {e}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{BridgeTopic, Text64, BRIDGE_SEND};

    #[test]
    fn a_stage_whose_heartbeat_crosses_a_bridge_shows_as_remote_with_the_link() {
        let mut link = BridgeLink {
            stage: Text64::new("bridge"),
            endpoint: Text64::new("listen tcp/127.0.0.1:7447"),
            connected: 1,
            rtt_last_us: 350.0,
            rtt_p50_us: 500.0,
            topic_count: 2,
            ..Default::default()
        };
        link.topics[0] = BridgeTopic {
            name: Text64::new("inpainter/frame"),
            direction: BRIDGE_SEND,
            messages: 10,
            wire_bytes: 3_000_000,
            ..Default::default()
        };
        link.topics[1] = BridgeTopic {
            name: Text64::new("perception/health"),
            direction: BRIDGE_RECEIVE,
            messages: 5,
            wire_bytes: 1000,
            ..Default::default()
        };
        let status = LinkStatus::of(&link);
        assert_eq!(status.remote_stages().collect::<Vec<_>>(), ["perception"]);
        assert!((status.topics[0].bytes_per_message - 300_000.0).abs() < 1e-9);
        assert!((status.rtt_p50_ms - 0.5).abs() < 1e-9);
        let stage = |name: &str, remote_via: Option<String>| StageStatus {
            name: name.into(),
            backend: "b".into(),
            pid: 1,
            state: "running".into(),
            restarts: 0,
            supervision: None,
            last_event: None,
            rate_hz: 15.0,
            processing_p50_us: 1.0,
            processing_p99_us: 2.0,
            dropped: 0,
            remote_via,
        };
        let observed = Observed {
            stages: vec![
                stage("perception", Some("bridge".into())),
                stage("lifter", None),
            ],
            links: vec![status],
        };
        let text = table(&observed);
        assert!(text.contains("running (remote)"), "{text}");
        assert!(text.contains("peer answers, round trip 0.35 ms"), "{text}");
        assert!(text.contains("inpainter/frame"), "{text}");
    }
}
