//! `svm bench transport`: one frame from one process to another, over iceoryx2 shared memory
//! and over the copying transports other robot stacks use (a Unix domain socket with
//! length-prefixed frames, and TCP on loopback as ZeroMQ-style systems use).
//!
//! Each message is timed one way on `CLOCK_MONOTONIC` (shared by both processes): from the
//! moment the sender's payload is written (in place in the loaned sample for iceoryx2, in its
//! own buffer for the sockets) until the receiver has read every byte of it. The receiver then
//! acknowledges, so messages never queue and every sample is a cold, isolated latency.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use shm_types::{monotonic_ns, RgbdFrame};

use svm_supervisor::{Endpoint, PrivateDomain};

/// The transports compared.
pub const TRANSPORTS: [&str; 3] = ["iceoryx2", "uds", "tcp"];

/// A payload size and its label.
#[derive(Clone, Debug)]
pub struct Payload {
    /// What the payload is, e.g. `RgbdFrame 640x480`.
    pub label: String,
    /// Bytes per message.
    pub size_bytes: usize,
}

/// The payloads: small messages up to a full 640×480 `RgbdFrame` and a 1280×720 RGB-D frame.
pub fn payloads() -> Vec<Payload> {
    let frame_640 = std::mem::size_of::<RgbdFrame>();
    // The same header and layout (RGB8 + u16 depth) at 1280×720.
    let frame_720 = frame_640 - 640 * 480 * 5 + 1280 * 720 * 5;
    [
        ("64 B", 64),
        ("1 KiB", 1024),
        ("64 KiB", 64 * 1024),
        ("RgbdFrame 640x480", frame_640),
        ("RGB-D 1280x720", frame_720),
    ]
    .into_iter()
    .map(|(label, size_bytes)| Payload {
        label: label.to_string(),
        size_bytes,
    })
    .collect()
}

/// One row of `transport.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TransportResult {
    /// `iceoryx2`, `uds` or `tcp`.
    pub transport: String,
    /// The payload's label.
    pub payload: String,
    /// Bytes per message.
    pub size_bytes: usize,
    /// Messages timed.
    pub messages: usize,
    /// Median one-way latency (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Slowest (µs).
    pub max_us: f64,
    /// Mean (µs).
    pub mean_us: f64,
    /// Payload bytes per second over the whole timed run (messages one after another).
    pub throughput_mb_s: f64,
    /// This transport's p50 over iceoryx2's at the same size.
    pub p50_ratio_to_iceoryx2: f64,
}

/// What the receiver reports.
#[derive(Debug, Serialize, Deserialize)]
struct PeerReport {
    latencies_ns: Vec<u64>,
    checksum_errors: usize,
}

/// The bytes of message `i`: a pattern the receiver checks, then the send stamp in the first
/// eight bytes.
fn fill(buffer: &mut [u8], i: usize) {
    for (j, b) in buffer.iter_mut().enumerate() {
        *b = (j as u8) ^ (i as u8);
    }
}

/// Reads every byte (summed as 64-bit words, as a consumer that touches the whole frame
/// would), returns the stamp and whether the pattern is intact at every 4093rd byte.
fn consume(payload: &[u8], i: usize) -> (u64, bool) {
    let mut stamp = [0u8; 8];
    stamp.copy_from_slice(&payload[..8]);
    let body = &payload[8..];
    let mut words = body.chunks_exact(8);
    let mut sum = 0u64;
    for w in &mut words {
        let mut b = [0u8; 8];
        b.copy_from_slice(w);
        sum = sum.wrapping_add(u64::from_ne_bytes(b));
    }
    for &b in words.remainder() {
        sum = sum.wrapping_add(b as u64);
    }
    std::hint::black_box(sum);
    let intact = (8..payload.len())
        .step_by(4093)
        .all(|j| payload[j] == (j as u8) ^ (i as u8));
    (u64::from_le_bytes(stamp), intact)
}

use svm_eval::stats::percentile;

/// Options of one run.
#[derive(Clone, Debug)]
pub struct TransportBench {
    /// Messages per size (after `warmup` untimed ones).
    pub messages_small: usize,
    /// Messages per size above 256 KiB.
    pub messages_large: usize,
    /// Untimed messages before each measurement.
    pub warmup: usize,
    /// The binary that runs the receiving side (`svm-bench-transport-peer`).
    pub peer_binary: PathBuf,
}

impl TransportBench {
    /// A full run, or a few seconds' one (`quick`), with the peer at `peer_binary`.
    pub fn new(quick: bool, peer_binary: PathBuf) -> Self {
        let (messages_small, messages_large) = if quick { (100, 20) } else { (2000, 300) };
        Self {
            messages_small,
            messages_large,
            warmup: if quick { 5 } else { 20 },
            peer_binary,
        }
    }

    fn messages(&self, size: usize) -> usize {
        if size > 256 * 1024 {
            self.messages_large
        } else {
            self.messages_small
        }
    }

    /// Runs every transport at every size.
    pub fn run(&self) -> Result<Vec<TransportResult>> {
        let mut results = Vec::new();
        for payload in payloads() {
            let mut iceoryx_p50 = f64::NAN;
            for transport in TRANSPORTS {
                let messages = self.messages(payload.size_bytes);
                let (latencies, total) = self.one(transport, payload.size_bytes, messages)?;
                let mut us: Vec<f64> = latencies.iter().map(|&n| n as f64 / 1e3).collect();
                us.sort_by(|a, b| a.total_cmp(b));
                let p50 = percentile(&us, 0.5);
                if transport == "iceoryx2" {
                    iceoryx_p50 = p50;
                }
                results.push(TransportResult {
                    transport: transport.to_string(),
                    payload: payload.label.clone(),
                    size_bytes: payload.size_bytes,
                    messages: us.len(),
                    p50_us: p50,
                    p99_us: percentile(&us, 0.99),
                    max_us: us.last().copied().unwrap_or(f64::NAN),
                    mean_us: us.iter().sum::<f64>() / us.len().max(1) as f64,
                    throughput_mb_s: (payload.size_bytes * messages) as f64
                        / total.as_secs_f64().max(1e-9)
                        / 1e6,
                    p50_ratio_to_iceoryx2: p50 / iceoryx_p50,
                });
            }
        }
        Ok(results)
    }

    /// One transport at one size: the one-way latencies and the wall time of the timed part.
    fn one(&self, transport: &str, size: usize, messages: usize) -> Result<(Vec<u64>, Duration)> {
        let total = self.warmup + messages;
        let tag = format!("svmbench{}x{size}{transport}", std::process::id());
        let mut peer = Command::new(&self.peer_binary);
        peer.args([
            "--transport",
            transport,
            "--size",
            &size.to_string(),
            "--messages",
            &total.to_string(),
            "--tag",
            &tag,
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
        let started_at;
        match transport {
            "iceoryx2" => {
                let domain = IceoryxDomain::new(&tag)?;
                let sender = IceoryxSender::new(&domain, &tag, size)?;
                let mut child = peer.spawn().context("starting the transport peer")?;
                sender.wait_for_peer(Duration::from_secs(10))?;
                let mut timed_from = None;
                for i in 0..total {
                    if i == self.warmup {
                        timed_from = Some(std::time::Instant::now());
                    }
                    sender.send(i, size)?;
                    sender.wait_ack(Duration::from_secs(5))?;
                }
                started_at = timed_from;
                let report = read_report(&mut child)?;
                drop(sender);
                drop(domain);
                finish(report, self.warmup, started_at)
            }
            "uds" => {
                let dir = std::env::temp_dir().join(&tag);
                std::fs::create_dir_all(&dir)?;
                let path = dir.join("socket");
                let listener = std::os::unix::net::UnixListener::bind(&path)
                    .with_context(|| format!("binding {}", path.display()))?;
                peer.args(["--address", &path.to_string_lossy()]);
                let mut child = peer.spawn().context("starting the transport peer")?;
                let (stream, _) = listener.accept()?;
                let result = stream_sender(stream, size, total, self.warmup);
                let report = read_report(&mut child);
                let _ = std::fs::remove_dir_all(&dir);
                let timed_from = result?;
                finish(report?, self.warmup, timed_from)
            }
            "tcp" => {
                let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
                let address = listener.local_addr()?.to_string();
                peer.args(["--address", &address]);
                let mut child = peer.spawn().context("starting the transport peer")?;
                let (stream, _) = listener.accept()?;
                stream.set_nodelay(true)?;
                let timed_from = stream_sender(stream, size, total, self.warmup)?;
                let report = read_report(&mut child)?;
                finish(report, self.warmup, timed_from)
            }
            other => bail!("unknown transport `{other}`; available: iceoryx2, uds, tcp"),
        }
    }
}

fn finish(
    report: PeerReport,
    warmup: usize,
    timed_from: Option<std::time::Instant>,
) -> Result<(Vec<u64>, Duration)> {
    if report.checksum_errors > 0 {
        bail!(
            "the receiver saw {} corrupted messages",
            report.checksum_errors
        );
    }
    let elapsed = timed_from.map(|t| t.elapsed()).unwrap_or_default();
    Ok((
        report.latencies_ns.into_iter().skip(warmup).collect(),
        elapsed,
    ))
}

fn read_report(child: &mut std::process::Child) -> Result<PeerReport> {
    let stdout = child.stdout.take().context("the peer's stdout")?;
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line)?;
    let status = child.wait()?;
    if !status.success() {
        bail!("the transport peer failed ({status})");
    }
    serde_json::from_str(&line).context("the transport peer's report")
}

/// Length-prefixed frames on a byte stream; an 8-byte acknowledgement back per message.
fn stream_sender<S: Read + Write>(
    mut stream: S,
    size: usize,
    total: usize,
    warmup: usize,
) -> Result<Option<std::time::Instant>> {
    let mut buffer = vec![0u8; size];
    let mut ack = [0u8; 8];
    let mut timed_from = None;
    for i in 0..total {
        if i == warmup {
            timed_from = Some(std::time::Instant::now());
        }
        fill(&mut buffer, i);
        buffer[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        stream.write_all(&(size as u64).to_le_bytes())?;
        stream.write_all(&buffer)?;
        stream.read_exact(&mut ack)?;
    }
    Ok(timed_from)
}

/// The receiving side (the `svm-bench-transport-peer` binary): prints one JSON line with the
/// one-way latencies it measured and its checksum errors.
pub fn peer(transport: &str, size: usize, messages: usize, tag: &str, address: &str) -> Result<()> {
    let mut latencies = Vec::with_capacity(messages);
    let mut errors = 0;
    match transport {
        "iceoryx2" => {
            let domain = IceoryxDomain::open(tag)?;
            let receiver = IceoryxReceiver::new(&domain, tag)?;
            receiver.hello()?;
            for i in 0..messages {
                let (latency, intact) = receiver.receive(i, Duration::from_secs(5))?;
                latencies.push(latency);
                errors += usize::from(!intact);
                receiver.ack()?;
            }
        }
        "uds" | "tcp" => {
            let mut stream: Box<dyn ReadWrite> = if transport == "uds" {
                Box::new(std::os::unix::net::UnixStream::connect(address)?)
            } else {
                let s = std::net::TcpStream::connect(address)?;
                s.set_nodelay(true)?;
                Box::new(s)
            };
            let mut buffer = vec![0u8; size];
            for i in 0..messages {
                let mut length = [0u8; 8];
                stream.read_exact(&mut length)?;
                let n = u64::from_le_bytes(length) as usize;
                if n != size {
                    bail!("frame of {n} bytes, expected {size}");
                }
                stream.read_exact(&mut buffer)?;
                let (stamp, intact) = consume(&buffer, i);
                latencies.push(monotonic_ns().saturating_sub(stamp));
                errors += usize::from(!intact);
                stream.write_all(&[0u8; 8])?;
            }
        }
        other => bail!("unknown transport `{other}`"),
    }
    let report = PeerReport {
        latencies_ns: latencies,
        checksum_errors: errors,
    };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

trait ReadWrite: Read + Write {}
impl<T: Read + Write> ReadWrite for T {}

/// A private iceoryx2 domain for one measurement, removed when dropped by its creator.
struct IceoryxDomain {
    node: Node<ipc::Service>,
    /// Declared after the node, so that it is dropped after it.
    _owned: Option<PrivateDomain>,
}

impl IceoryxDomain {
    fn new(tag: &str) -> Result<Self> {
        Self::make(tag, true)
    }

    fn open(tag: &str) -> Result<Self> {
        Self::make(tag, false)
    }

    fn make(tag: &str, owner: bool) -> Result<Self> {
        let endpoint = Endpoint {
            prefix: tag.to_string(),
            domain: format!("{tag}_"),
            iceoryx2_config: None,
            start: svm_stage::StartMode::Active,
        };
        let config = svm_stage::iceoryx_config(&endpoint.domain, None)?;
        let node = NodeBuilder::new()
            .config(&config)
            .create::<ipc::Service>()
            .map_err(|e| anyhow::anyhow!("iceoryx2 node: {e:?}"))?;
        Ok(Self {
            node,
            _owned: owner.then(|| PrivateDomain(endpoint)),
        })
    }

    fn name(s: &str) -> Result<ServiceName> {
        s.try_into()
            .map_err(|e| anyhow::anyhow!("service name {s}: {e:?}"))
    }

    /// The frame topic (one slot: the sender waits for each acknowledgement).
    fn frames(&self, tag: &str) -> Result<SliceTopic> {
        self.node
            .service_builder(&Self::name(&format!("{tag}/frame"))?)
            .publish_subscribe::<[u8]>()
            .subscriber_max_buffer_size(1)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("frame service: {e:?}"))
    }

    /// The acknowledgement topic.
    fn acks(&self, tag: &str) -> Result<AckTopic> {
        self.node
            .service_builder(&Self::name(&format!("{tag}/ack"))?)
            .publish_subscribe::<u64>()
            .subscriber_max_buffer_size(4)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("ack service: {e:?}"))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
        self.node
            .service_builder(&Self::name(name)?)
            .event()
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("event service {name}: {e:?}"))
    }
}

type SliceTopic =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>;
type AckTopic =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, u64, ()>;
type SlicePublisher = iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>;
type SliceSubscriber = iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>;
type AckPublisher = iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>;
type AckSubscriber = iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>;

struct IceoryxSender {
    frames: SlicePublisher,
    frame_event: iceoryx2::port::notifier::Notifier<ipc::Service>,
    acks: AckSubscriber,
    ack_event: iceoryx2::port::listener::Listener<ipc::Service>,
}

impl IceoryxSender {
    fn new(domain: &IceoryxDomain, tag: &str, size: usize) -> Result<Self> {
        let frames = domain
            .frames(tag)?
            .publisher_builder()
            .initial_max_slice_len(size)
            .create()
            .map_err(|e| anyhow::anyhow!("frame publisher: {e:?}"))?;
        let frame_event = domain
            .event(&format!("{tag}/frame_event"))?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("frame notifier: {e:?}"))?;
        let acks = domain
            .acks(tag)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("ack subscriber: {e:?}"))?;
        let ack_event = domain
            .event(&format!("{tag}/ack_event"))?
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("ack listener: {e:?}"))?;
        Ok(Self {
            frames,
            frame_event,
            acks,
            ack_event,
        })
    }

    /// Waits for the receiver's hello (its subscriber exists once it has sent it).
    fn wait_for_peer(&self, timeout: Duration) -> Result<()> {
        self.wait_ack(timeout)
    }

    fn send(&self, i: usize, size: usize) -> Result<()> {
        let sample = self
            .frames
            .loan_slice_uninit(size)
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        // Written in place, as a camera writes its frame into the loaned sample.
        let mut sample = sample.write_from_fn(|j| (j as u8) ^ (i as u8));
        sample.payload_mut()[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        sample.send().map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        self.frame_event
            .notify()
            .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        Ok(())
    }

    fn wait_ack(&self, timeout: Duration) -> Result<()> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if self
                .acks
                .receive()
                .map_err(|e| anyhow::anyhow!("ack: {e:?}"))?
                .is_some()
            {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                bail!("the transport peer did not answer within {timeout:?}");
            }
            // Blocks until the receiver's notification (no busy wait).
            self.ack_event
                .timed_wait(|_| {}, left)
                .map_err(|e| anyhow::anyhow!("ack wait: {e:?}"))?;
        }
    }
}

struct IceoryxReceiver {
    frames: SliceSubscriber,
    frame_event: iceoryx2::port::listener::Listener<ipc::Service>,
    acks: AckPublisher,
    ack_event: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl IceoryxReceiver {
    fn new(domain: &IceoryxDomain, tag: &str) -> Result<Self> {
        let frames = domain
            .frames(tag)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("frame subscriber: {e:?}"))?;
        let frame_event = domain
            .event(&format!("{tag}/frame_event"))?
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("frame listener: {e:?}"))?;
        let acks = domain
            .acks(tag)?
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("ack publisher: {e:?}"))?;
        let ack_event = domain
            .event(&format!("{tag}/ack_event"))?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("ack notifier: {e:?}"))?;
        Ok(Self {
            frames,
            frame_event,
            acks,
            ack_event,
        })
    }

    fn hello(&self) -> Result<()> {
        self.ack()
    }

    fn ack(&self) -> Result<()> {
        self.acks
            .send_copy(0)
            .map_err(|e| anyhow::anyhow!("ack send: {e:?}"))?;
        self.ack_event
            .notify()
            .map_err(|e| anyhow::anyhow!("ack notify: {e:?}"))?;
        Ok(())
    }

    /// Blocks for message `i`; its one-way latency and whether it arrived intact.
    fn receive(&self, i: usize, timeout: Duration) -> Result<(u64, bool)> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(sample) = self
                .frames
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                let (stamp, intact) = consume(sample.payload(), i);
                return Ok((monotonic_ns().saturating_sub(stamp), intact));
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                bail!("no message {i} within {timeout:?}");
            }
            self.frame_event
                .timed_wait(|_| {}, left)
                .map_err(|e| anyhow::anyhow!("frame wait: {e:?}"))?;
        }
    }
}

/// The Markdown table of the results.
pub fn markdown(results: &[TransportResult]) -> String {
    let mut s = String::from(
        "| payload | bytes | transport | p50 µs | p99 µs | max µs | MB/s | p50 / iceoryx2 |\n|---|---:|---|---:|---:|---:|---:|---:|\n",
    );
    for r in results {
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1}× |\n",
            r.payload,
            r.size_bytes,
            r.transport,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.throughput_mb_s,
            r.p50_ratio_to_iceoryx2
        ));
    }
    s
}

/// Writes `transport.json` into `dir`.
pub fn write_json(dir: &Path, results: &[TransportResult]) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("transport.json");
    std::fs::write(&path, serde_json::to_string_pretty(results)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}
