//! `svm bench transport`: one frame from one process to another, over iceoryx2 shared memory
//! and over the copying transports other robot stacks use (a Unix domain socket with
//! length-prefixed frames, and TCP on loopback as ZeroMQ-style systems use).
//!
//! Each message is timed one way on `CLOCK_MONOTONIC` (shared by both processes), from the
//! moment the sender's payload is written (in place in the loaned sample for iceoryx2, in its
//! own buffer for the sockets), in two modes:
//! - **hand-off**: until the receiver holds the message and has read its header, the payload
//!   untouched: what the transport itself costs (for a socket that includes copying every
//!   byte into the receiver's buffer; for iceoryx2 it is a pointer becoming visible);
//! - **read**: until the receiver has read every byte, as a consumer of the whole frame would.
//!
//! The receiver then acknowledges, so messages never queue and every sample is a cold,
//! isolated latency. Both sides also measure their own thread's CPU time per message
//! (`CLOCK_THREAD_CPUTIME_ID`), the sender's from the written payload to the acknowledgement:
//! copies cost CPU even where latency hides them.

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

/// How much of a message the receiver reads before it counts as delivered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The receiver holds the message and has read its header (the send stamp and the first
    /// 56 bytes after it); the payload is not touched.
    Handoff,
    /// The receiver has read every byte.
    Read,
}

impl Mode {
    /// Both modes, hand-off first.
    pub const ALL: [Mode; 2] = [Mode::Handoff, Mode::Read];

    /// `handoff` or `read`, as in the JSON and the peer's `--mode` (clap's kebab-case name).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Handoff => "handoff",
            Mode::Read => "read",
        }
    }
}

/// How the receiver waits for a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Wait {
    /// Blocked until woken, as every stage waits: on the iceoryx2 event, in the socket's
    /// `read`. The latency includes the wake-up of the receiving process.
    Event,
    /// Already awake, polling (`receive` on the subscriber, non-blocking `read` on the
    /// socket): the latency is the transport's alone. A measurement technique of this bench
    /// only; no stage polls.
    Poll,
}

impl Wait {
    /// Both, blocking first.
    pub const ALL: [Wait; 2] = [Wait::Event, Wait::Poll];

    /// `event` or `poll`, as in the JSON and the peer's `--wait` (clap's kebab-case name).
    pub fn name(self) -> &'static str {
        match self {
            Wait::Event => "event",
            Wait::Poll => "poll",
        }
    }
}

/// One row of `transport.json`: one transport, payload size, mode and wait.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TransportResult {
    /// `iceoryx2`, `uds` or `tcp`.
    pub transport: String,
    /// `handoff` or `read`.
    pub mode: Mode,
    /// `event` (the receiver blocked until woken) or `poll` (already awake).
    pub wait: Wait,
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
    /// This transport's p50 over iceoryx2's at the same size, mode and wait.
    pub p50_ratio_to_iceoryx2: f64,
    /// The sender's CPU time per message (µs, mean): sending and taking the acknowledgement,
    /// writing the payload excluded.
    pub sender_cpu_us: f64,
    /// The receiver's CPU time per message (µs, mean): from waiting for the message (`event`;
    /// time blocked costs none) or from its arrival (`poll`) to sending the acknowledgement.
    pub receiver_cpu_us: f64,
}

/// What the receiver reports.
#[derive(Debug, Serialize, Deserialize)]
struct PeerReport {
    latencies_ns: Vec<u64>,
    cpu_ns: Vec<u64>,
    checksum_errors: usize,
}

/// This thread's CPU time (ns).
fn thread_cpu_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if rc != 0 {
        return 0;
    }
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// The bytes of message `i`: a pattern the receiver checks, then the send stamp in the first
/// eight bytes.
fn fill(buffer: &mut [u8], i: usize) {
    for (j, b) in buffer.iter_mut().enumerate() {
        *b = (j as u8) ^ (i as u8);
    }
}

/// Bytes of the header the receiver reads in hand-off mode (the stamp included).
const HEADER_BYTES: usize = 64;

/// What the receiver does with message `i`: returns its stamp and whether the pattern is
/// intact. Hand-off reads the header only; read sums every byte as 64-bit words (as a
/// consumer that touches the whole frame would) and checks every 4093rd byte.
fn consume(payload: &[u8], i: usize, mode: Mode) -> (u64, bool) {
    let mut stamp = [0u8; 8];
    stamp.copy_from_slice(&payload[..8]);
    let intact_at = |j: usize| payload[j] == (j as u8) ^ (i as u8);
    if mode == Mode::Handoff {
        let intact = (8..payload.len().min(HEADER_BYTES)).all(intact_at);
        return (u64::from_le_bytes(stamp), intact);
    }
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
    let intact = (8..payload.len()).step_by(4093).all(intact_at);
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

    /// Runs every transport at every size, in both modes and both waits.
    pub fn run(&self) -> Result<Vec<TransportResult>> {
        let mut results = Vec::new();
        for payload in payloads() {
            for (mode, wait) in Mode::ALL
                .into_iter()
                .flat_map(|m| Wait::ALL.map(|w| (m, w)))
            {
                let mut iceoryx_p50 = f64::NAN;
                for transport in TRANSPORTS {
                    let messages = self.messages(payload.size_bytes);
                    let run = self.one(transport, (mode, wait), payload.size_bytes, messages)?;
                    let mut us: Vec<f64> =
                        run.latencies_ns.iter().map(|&n| n as f64 / 1e3).collect();
                    us.sort_by(|a, b| a.total_cmp(b));
                    let p50 = percentile(&us, 0.5);
                    if transport == "iceoryx2" {
                        iceoryx_p50 = p50;
                    }
                    results.push(TransportResult {
                        transport: transport.to_string(),
                        mode,
                        wait,
                        payload: payload.label.clone(),
                        size_bytes: payload.size_bytes,
                        messages: us.len(),
                        p50_us: p50,
                        p99_us: percentile(&us, 0.99),
                        max_us: us.last().copied().unwrap_or(f64::NAN),
                        mean_us: mean(&us),
                        throughput_mb_s: (payload.size_bytes * messages) as f64
                            / run.elapsed.as_secs_f64().max(1e-9)
                            / 1e6,
                        p50_ratio_to_iceoryx2: p50 / iceoryx_p50,
                        sender_cpu_us: mean_us(&run.sender_cpu_ns),
                        receiver_cpu_us: mean_us(&run.receiver_cpu_ns),
                    });
                }
            }
        }
        Ok(results)
    }

    /// One transport at one size, mode and wait.
    fn one(
        &self,
        transport: &str,
        (mode, wait): (Mode, Wait),
        size: usize,
        messages: usize,
    ) -> Result<Timed> {
        let total = self.warmup + messages;
        let tag = format!(
            "svmbench{}x{size}{transport}{}{}",
            std::process::id(),
            mode.name(),
            wait.name()
        );
        let mut peer = Command::new(&self.peer_binary);
        peer.args([
            "--transport",
            transport,
            "--mode",
            mode.name(),
            "--wait",
            wait.name(),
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
                let mut cpu_ns = Vec::with_capacity(total);
                for i in 0..total {
                    if i == self.warmup {
                        timed_from = Some(std::time::Instant::now());
                    }
                    let cpu_from = sender.send(i, size)?;
                    sender.wait_ack(Duration::from_secs(5))?;
                    cpu_ns.push(thread_cpu_ns().saturating_sub(cpu_from));
                }
                started_at = timed_from;
                let report = read_report(&mut child)?;
                drop(sender);
                drop(domain);
                finish(report, cpu_ns, self.warmup, started_at)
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
                let (timed_from, cpu_ns) = result?;
                finish(report?, cpu_ns, self.warmup, timed_from)
            }
            "tcp" => {
                let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
                let address = listener.local_addr()?.to_string();
                peer.args(["--address", &address]);
                let mut child = peer.spawn().context("starting the transport peer")?;
                let (stream, _) = listener.accept()?;
                stream.set_nodelay(true)?;
                let (timed_from, cpu_ns) = stream_sender(stream, size, total, self.warmup)?;
                let report = read_report(&mut child)?;
                finish(report, cpu_ns, self.warmup, timed_from)
            }
            other => bail!("unknown transport `{other}`; available: iceoryx2, uds, tcp"),
        }
    }
}

/// The timed part of one measurement.
struct Timed {
    latencies_ns: Vec<u64>,
    sender_cpu_ns: Vec<u64>,
    receiver_cpu_ns: Vec<u64>,
    /// Wall time of the timed messages, one after another.
    elapsed: Duration,
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

fn mean_us(ns: &[u64]) -> f64 {
    ns.iter().sum::<u64>() as f64 / ns.len().max(1) as f64 / 1e3
}

fn finish(
    report: PeerReport,
    sender_cpu_ns: Vec<u64>,
    warmup: usize,
    timed_from: Option<std::time::Instant>,
) -> Result<Timed> {
    if report.checksum_errors > 0 {
        bail!(
            "the receiver saw {} corrupted messages",
            report.checksum_errors
        );
    }
    Ok(Timed {
        latencies_ns: report.latencies_ns.into_iter().skip(warmup).collect(),
        sender_cpu_ns: sender_cpu_ns.into_iter().skip(warmup).collect(),
        receiver_cpu_ns: report.cpu_ns.into_iter().skip(warmup).collect(),
        elapsed: timed_from.map(|t| t.elapsed()).unwrap_or_default(),
    })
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
/// Returns when the timed part began and the CPU time of each message's send and
/// acknowledgement.
fn stream_sender<S: Read + Write>(
    mut stream: S,
    size: usize,
    total: usize,
    warmup: usize,
) -> Result<(Option<std::time::Instant>, Vec<u64>)> {
    let mut buffer = vec![0u8; size];
    let mut ack = [0u8; 8];
    let mut timed_from = None;
    let mut cpu_ns = Vec::with_capacity(total);
    for i in 0..total {
        if i == warmup {
            timed_from = Some(std::time::Instant::now());
        }
        fill(&mut buffer, i);
        let cpu_from = thread_cpu_ns();
        buffer[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        stream.write_all(&(size as u64).to_le_bytes())?;
        stream.write_all(&buffer)?;
        stream.read_exact(&mut ack)?;
        cpu_ns.push(thread_cpu_ns().saturating_sub(cpu_from));
    }
    Ok((timed_from, cpu_ns))
}

/// What the receiving side is told (the `svm-bench-transport-peer` binary's flags).
#[derive(Clone, Debug)]
pub struct PeerOptions {
    /// `iceoryx2`, `uds` or `tcp`.
    pub transport: String,
    /// How much of each message it reads.
    pub mode: Mode,
    /// How it waits for each message.
    pub wait: Wait,
    /// Payload bytes per message.
    pub size: usize,
    /// Messages to receive.
    pub messages: usize,
    /// The measurement's tag (iceoryx2 domain and service names).
    pub tag: String,
    /// The socket's address (uds: a path; tcp: 127.0.0.1:PORT).
    pub address: String,
}

/// The receiving side (the `svm-bench-transport-peer` binary): prints one JSON line with the
/// one-way latencies it measured, its CPU time per message and its checksum errors.
pub fn peer(options: &PeerOptions) -> Result<()> {
    let PeerOptions {
        transport,
        mode,
        wait,
        size,
        messages,
        tag,
        address,
    } = options;
    let (mode, wait, size, messages) = (*mode, *wait, *size, *messages);
    let mut latencies = Vec::with_capacity(messages);
    let mut cpu_ns = Vec::with_capacity(messages);
    let mut errors = 0;
    match transport.as_str() {
        "iceoryx2" => {
            let domain = IceoryxDomain::open(tag)?;
            let receiver = IceoryxReceiver::new(&domain, tag)?;
            receiver.hello()?;
            for i in 0..messages {
                let waiting_from = thread_cpu_ns();
                let received = receiver.receive(i, (mode, wait), Duration::from_secs(5))?;
                latencies.push(received.latency_ns);
                errors += usize::from(!received.intact);
                receiver.ack()?;
                let cpu_from = match wait {
                    Wait::Event => waiting_from,
                    Wait::Poll => received.arrived_cpu_ns,
                };
                cpu_ns.push(thread_cpu_ns().saturating_sub(cpu_from));
            }
        }
        "uds" | "tcp" => {
            let poll = wait == Wait::Poll;
            let mut stream: Box<dyn ReadWrite> = if transport == "uds" {
                let s = std::os::unix::net::UnixStream::connect(address)?;
                s.set_nonblocking(poll)?;
                Box::new(s)
            } else {
                let s = std::net::TcpStream::connect(address)?;
                s.set_nodelay(true)?;
                s.set_nonblocking(poll)?;
                Box::new(s)
            };
            let mut buffer = vec![0u8; size];
            for i in 0..messages {
                let waiting_from = thread_cpu_ns();
                let mut length = [0u8; 8];
                let arrived_cpu_ns = read_all(&mut stream, &mut length)?;
                let n = u64::from_le_bytes(length) as usize;
                if n != size {
                    bail!("frame of {n} bytes, expected {size}");
                }
                // A byte stream hands a message over by copying all of it: both modes copy.
                read_all(&mut stream, &mut buffer)?;
                let (stamp, intact) = consume(&buffer, i, mode);
                latencies.push(monotonic_ns().saturating_sub(stamp));
                errors += usize::from(!intact);
                write_all(&mut stream, &[0u8; 8])?;
                let cpu_from = if poll { arrived_cpu_ns } else { waiting_from };
                cpu_ns.push(thread_cpu_ns().saturating_sub(cpu_from));
            }
        }
        other => bail!("unknown transport `{other}`"),
    }
    let report = PeerReport {
        latencies_ns: latencies,
        cpu_ns,
        checksum_errors: errors,
    };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

trait ReadWrite: Read + Write {}
impl<T: Read + Write> ReadWrite for T {}

/// Fills `buffer` from a blocking or non-blocking stream (polling: `WouldBlock` is retried at
/// once); returns the thread's CPU time when the first bytes arrived.
fn read_all(stream: &mut dyn ReadWrite, buffer: &mut [u8]) -> Result<u64> {
    let mut filled = 0;
    let mut arrived = None;
    while filled < buffer.len() {
        match stream.read(&mut buffer[filled..]) {
            Ok(0) => bail!("the sender closed the stream"),
            Ok(n) => {
                arrived.get_or_insert_with(thread_cpu_ns);
                filled += n;
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(arrived.unwrap_or_else(thread_cpu_ns))
}

/// Writes all of `bytes` to a blocking or non-blocking stream.
fn write_all(stream: &mut dyn ReadWrite, bytes: &[u8]) -> Result<()> {
    let mut written = 0;
    while written < bytes.len() {
        match stream.write(&bytes[written..]) {
            Ok(n) => written += n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
                ) =>
            {
                std::hint::spin_loop()
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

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

    /// Loans a sample, writes message `i` into it and sends it; returns the thread's CPU time
    /// once the payload was written.
    fn send(&self, i: usize, size: usize) -> Result<u64> {
        let sample = self
            .frames
            .loan_slice_uninit(size)
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        // Written in place, as a camera writes its frame into the loaned sample.
        let mut sample = sample.write_from_fn(|j| (j as u8) ^ (i as u8));
        let cpu_from = thread_cpu_ns();
        sample.payload_mut()[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        sample.send().map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        self.frame_event
            .notify()
            .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        Ok(cpu_from)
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

/// One message as the receiver got it.
struct Received {
    /// Its one-way latency.
    latency_ns: u64,
    /// Whether the pattern checked was intact.
    intact: bool,
    /// The thread's CPU time when the sample was in hand.
    arrived_cpu_ns: u64,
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

    /// Waits for message `i` (blocked on the event, or polling).
    fn receive(&self, i: usize, (mode, wait): (Mode, Wait), timeout: Duration) -> Result<Received> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(sample) = self
                .frames
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                let arrived_cpu_ns = thread_cpu_ns();
                let (stamp, intact) = consume(sample.payload(), i, mode);
                let latency_ns = monotonic_ns().saturating_sub(stamp);
                if wait == Wait::Poll {
                    // The sender notified as always: drain it, so that it never piles up.
                    self.frame_event
                        .try_wait(|_| {})
                        .map_err(|e| anyhow::anyhow!("frame event: {e:?}"))?;
                }
                return Ok(Received {
                    latency_ns,
                    intact,
                    arrived_cpu_ns,
                });
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                bail!("no message {i} within {timeout:?}");
            }
            match wait {
                Wait::Event => {
                    self.frame_event
                        .timed_wait(|_| {}, left)
                        .map_err(|e| anyhow::anyhow!("frame wait: {e:?}"))?;
                }
                Wait::Poll => std::hint::spin_loop(),
            }
        }
    }
}

/// The Markdown table of the results.
pub fn markdown(results: &[TransportResult]) -> String {
    let mut s = String::from(
        "| payload | bytes | mode | wait | transport | p50 µs | p99 µs | max µs | MB/s | p50 / iceoryx2 | sender CPU µs | receiver CPU µs |\n|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in results {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1}× | {:.1} | {:.1} |\n",
            r.payload,
            r.size_bytes,
            r.mode.name(),
            r.wait.name(),
            r.transport,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.throughput_mb_s,
            r.p50_ratio_to_iceoryx2,
            r.sender_cpu_us,
            r.receiver_cpu_us,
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn the_peer_parses_every_mode_and_wait_by_the_name_the_sender_passes() {
        for mode in Mode::ALL {
            assert_eq!(Mode::from_str(mode.name(), false), Ok(mode));
        }
        for wait in Wait::ALL {
            assert_eq!(Wait::from_str(wait.name(), false), Ok(wait));
        }
        assert!(Mode::from_str("all", false).is_err());
    }
}
