//! The bridge stage as a node: local samples of the sent topics go out on Zenoh (the newest
//! only, encoded), samples of the received topics come in on Zenoh's threads, wait in a slot
//! of one per topic and are published here when the stage wakes; pings measure the link.

use std::any::Any;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use shm_types::{
    monotonic_ns, BridgeLink, BridgeTopic, InpaintedFrame, PixelTarget, PointTarget, RgbdFrame,
    RobotState, StageHealth, TaskGoal, TaskStatus, Text64, BRIDGE_LINK_TIMEOUT_S, BRIDGE_RECEIVE,
    BRIDGE_SEND,
};
use svm_stage::{ExternalWake, Handled, Input, Node, Output, Stage, StageError, Wakes};
use zenoh::bytes::ZBytes;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::link::{zenoh_config, Endpoint, LinkError, Ping, RoundTrips};
use crate::topics::{Direction, MessageKind, Route};
use crate::wire::{FrameCodec, WireError, WireMessage};

/// How often the bridge pings its peer.
pub const PING_PERIOD: Duration = Duration::from_millis(200);
/// How often it publishes its [`BridgeLink`] report.
pub const REPORT_PERIOD: Duration = Duration::from_millis(500);
/// How long a sent frame may go unacknowledged before the next one is sent anyway (a lost
/// frame, or a lost acknowledgement): the servo's target age limit.
pub const FRAME_ACK_TIMEOUT: Duration = Duration::from_millis(500);

/// What a bridge forwards, and how.
#[derive(Clone, Debug)]
pub struct BridgeConfig {
    /// Where it meets its peer.
    pub endpoint: Endpoint,
    /// The key root both bridges share.
    pub key: String,
    /// The topics it carries, each one way.
    pub routes: Vec<Route>,
    /// How frames are encoded.
    pub codec: FrameCodec,
}

/// Why the bridge stopped.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the variants' messages say what they mean
pub enum BridgeError {
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("cannot encode `{topic}`: {source}")]
    Encode {
        topic: String,
        #[source]
        source: WireError,
    },
    #[error("cannot put `{key}` on the Zenoh session: {why}")]
    Put { key: String, why: String },
}

/// What woke the bridge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BridgeInput {
    /// A sample on the `n`-th sent topic.
    Local(usize),
    /// Samples arrived from the peer.
    Remote,
}

/// The bridge's intervals.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BridgeTick {
    /// Ping the peer; on its return, resend the newest small messages.
    Ping,
    /// Publish the link report.
    Report,
}

/// Recent codec times (µs), for the report's median.
#[derive(Debug, Default)]
struct RecentTimes(VecDeque<f32>);

impl RecentTimes {
    fn record(&mut self, took: Duration) {
        if self.0.len() == 64 {
            self.0.pop_front();
        }
        self.0.push_back(took.as_secs_f32() * 1e6);
    }

    fn p50(&self) -> f32 {
        let mut v: Vec<f32> = self.0.iter().copied().collect();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    }
}

/// What one topic moved, for the report.
#[derive(Debug, Default)]
struct Counts {
    messages: u64,
    wire_bytes: u64,
    refused: u64,
    times: RecentTimes,
}

impl Counts {
    fn report(&self, topic: &str, direction: u32, dropped: u64) -> BridgeTopic {
        BridgeTopic {
            name: Text64::new(topic),
            direction,
            messages: self.messages,
            wire_bytes: self.wire_bytes,
            dropped,
            refused: self.refused,
            codec_p50_us: self.times.p50(),
            ..Default::default()
        }
    }
}

/// A sent topic, whatever its type.
trait Outgoing {
    fn bind(
        &self,
        wakes: Wakes<BridgeInput, BridgeTick>,
        name: BridgeInput,
    ) -> Wakes<BridgeInput, BridgeTick>;
    /// Puts the newest local sample on the wire; `None` when none was waiting.
    fn forward(&mut self) -> Result<Option<u64>, BridgeError>;
    /// Puts the newest message sent so far on the wire again (the goal only: a peer that
    /// just (re)connected gets the goal it missed).
    fn resend(&mut self) -> Result<(), BridgeError>;
    fn report(&self) -> BridgeTopic;
    fn skipped(&self) -> u64;
    /// Sends one frame at a time: `since` is cleared by the peer's acknowledgement.
    fn pace(&mut self, since: Arc<AtomicU64>);
}

struct Outbound<T: WireMessage> {
    topic: String,
    input: Input<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    codec: FrameCodec,
    /// Whether the newest message is sent again when the peer (re)connects.
    resendable: bool,
    last: Option<Vec<u8>>,
    counts: Counts,
    /// Samples not sent because no subscriber on the other side matched.
    unmatched: u64,
    /// Frames not sent because the previous one was still unacknowledged.
    held_back: u64,
    /// Frames only: when the frame on the wire was sent (ns; 0: none unacknowledged). One
    /// frame is in flight at a time: the peer's bridge acknowledges each on arrival, so a
    /// link slower than the camera sends fewer, fresh frames instead of queueing old ones in
    /// Zenoh's and the kernel's buffers.
    in_flight_since: Option<Arc<AtomicU64>>,
}

impl<T: WireMessage> Outbound<T> {
    fn put(&self, payload: Vec<u8>) -> Result<(), BridgeError> {
        self.publisher
            .put(ZBytes::from(payload))
            .wait()
            .map_err(|e| BridgeError::Put {
                key: self.publisher.key_expr().to_string(),
                why: e.to_string(),
            })
    }
}

impl<T: WireMessage> Outgoing for Outbound<T> {
    fn bind(
        &self,
        wakes: Wakes<BridgeInput, BridgeTick>,
        name: BridgeInput,
    ) -> Wakes<BridgeInput, BridgeTick> {
        wakes.on(&self.input, name)
    }

    fn forward(&mut self) -> Result<Option<u64>, BridgeError> {
        let Some(sample) = self.input.latest()? else {
            return Ok(None);
        };
        // Nobody on the other side (no peer yet, or a lost link): a frame is not worth its
        // encoding. The goal is kept for the peer's (re)connection all the same.
        let matched = self
            .publisher
            .matching_status()
            .wait()
            .map(|m| m.matching())
            .unwrap_or(true);
        if !matched && !self.resendable {
            self.unmatched += 1;
            return Ok(None);
        }
        if let Some(since) = &self.in_flight_since {
            let sent = since.load(Ordering::Acquire);
            if sent != 0
                && monotonic_ns().saturating_sub(sent) < FRAME_ACK_TIMEOUT.as_nanos() as u64
            {
                // The previous frame is still on its way: this one is dropped, never queued.
                self.held_back += 1;
                return Ok(None);
            }
        }
        let started = Instant::now();
        let mut payload = Vec::with_capacity(if size_of::<T>() > 4096 {
            96 * 1024
        } else {
            256
        });
        sample
            .encode(&self.codec, &mut payload)
            .map_err(|source| BridgeError::Encode {
                topic: self.topic.clone(),
                source,
            })?;
        drop(sample);
        self.counts.times.record(started.elapsed());
        self.counts.messages += 1;
        self.counts.wire_bytes += payload.len() as u64;
        if self.resendable {
            self.last = Some(payload.clone());
        }
        if let Some(since) = &self.in_flight_since {
            since.store(monotonic_ns(), Ordering::Release);
        }
        self.put(payload)?;
        Ok(Some(self.counts.messages))
    }

    fn resend(&mut self) -> Result<(), BridgeError> {
        match self.last.clone() {
            Some(payload) => self.put(payload),
            None => Ok(()),
        }
    }

    fn report(&self) -> BridgeTopic {
        self.counts.report(&self.topic, BRIDGE_SEND, self.skipped())
    }

    fn skipped(&self) -> u64 {
        self.input.skipped() + self.held_back
    }

    fn pace(&mut self, since: Arc<AtomicU64>) {
        self.in_flight_since = Some(since);
    }
}

/// A received topic, whatever its type.
trait Incoming {
    /// Decodes `payload` and publishes it here (a malformed one is refused and counted).
    fn deliver(&mut self, payload: &[u8]) -> Result<(), StageError>;
    fn report(&self, replaced: u64) -> BridgeTopic;
}

struct Inbound<T: WireMessage> {
    topic: String,
    output: Output<T>,
    /// Where a payload is decoded before it is published: nothing half-decoded is sent.
    scratch: Box<T>,
    counts: Counts,
}

/// A pixel target's `localized_ns` was stamped on the other host's clock, which means
/// nothing here: it becomes the instant the target arrived, so that capture → localized
/// latency on this host includes the link. Every other stamp passes untouched (the capture
/// stamps are this host's own, carried there and back).
fn restamp_on_arrival<T: 'static>(message: &mut T) {
    if let Some(p) = (message as &mut dyn Any).downcast_mut::<PixelTarget>() {
        p.trace.localized_ns = monotonic_ns();
    }
}

impl<T: WireMessage> Incoming for Inbound<T> {
    fn deliver(&mut self, payload: &[u8]) -> Result<(), StageError> {
        let started = Instant::now();
        if let Err(e) = T::decode(payload, &mut self.scratch) {
            self.counts.refused += 1;
            if self.counts.refused.is_power_of_two() {
                tracing::warn!(topic = %self.topic, refused = self.counts.refused, "payload refused: {e}");
            }
            return Ok(());
        }
        self.counts.times.record(started.elapsed());
        restamp_on_arrival(&mut *self.scratch);
        self.counts.messages += 1;
        self.counts.wire_bytes += payload.len() as u64;
        let decoded = &*self.scratch;
        self.output.publish(|slot| *slot = *decoded)
    }

    fn report(&self, replaced: u64) -> BridgeTopic {
        self.counts.report(&self.topic, BRIDGE_RECEIVE, replaced)
    }
}

/// The newest payload of a received topic, waiting for the stage.
#[derive(Debug, Default)]
struct Pending {
    payload: Option<ZBytes>,
    /// Payloads replaced by a newer one before the stage published them.
    replaced: u64,
}

type PendingSlots = Arc<Mutex<Vec<Pending>>>;

/// The bridge stage.
pub struct BridgeStage {
    stage: String,
    endpoint: Endpoint,
    outgoing: Vec<Box<dyn Outgoing>>,
    incoming: Vec<(Box<dyn Incoming>, u64)>,
    pending: PendingSlots,
    round_trips: Arc<Mutex<RoundTrips>>,
    ping: zenoh::pubsub::Publisher<'static>,
    nonce: u64,
    connected: bool,
    resends_left: u32,
    link: Output<BridgeLink>,
    // Held for their lifetime: dropping one undeclares it. Declared after the session's
    // users above so that they go first.
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _pong: Arc<zenoh::pubsub::Publisher<'static>>,
    _wake: ExternalWake,
    session: zenoh::Session,
}

fn declare_error(key: &str) -> impl Fn(zenoh::Error) -> LinkError + '_ {
    move |e| LinkError::Declare {
        key: key.to_string(),
        why: e.to_string(),
    }
}

/// Where the receiving bridge acknowledges each frame of `topic`.
fn ack_key(key: &str, topic: &str) -> String {
    format!("{key}/_link/ack/{topic}")
}

/// A nonce that tells this bridge instance's pings from its peer's.
fn instance_nonce() -> u64 {
    (std::process::id() as u64) << 32 ^ monotonic_ns()
}

impl BridgeStage {
    /// Opens the Zenoh session, a port for every route and the ping, and says what wakes the
    /// bridge.
    pub fn open(
        stage: &Stage,
        config: &BridgeConfig,
    ) -> Result<(Self, Wakes<BridgeInput, BridgeTick>), BridgeError> {
        let session = zenoh::open(zenoh_config(&config.endpoint)?)
            .wait()
            .map_err(|e| LinkError::Open {
                endpoint: config.endpoint.to_string(),
                why: e.to_string(),
            })?;
        let names = stage.names();
        let (waker, wake) = stage.external_wake("remote")?;
        let pending: PendingSlots = Arc::default();
        let mut outgoing: Vec<Box<dyn Outgoing>> = Vec::new();
        let mut incoming: Vec<(Box<dyn Incoming>, u64)> = Vec::new();
        let mut subscribers = Vec::new();
        // Pings, their answers and frame acknowledgements: tiny, first in every queue.
        let link_publisher = |key: &str| {
            session
                .declare_publisher(key.to_string())
                .congestion_control(CongestionControl::Drop)
                .priority(Priority::RealTime)
                .express(true)
                .wait()
                .map_err(declare_error(key))
        };
        for route in &config.routes {
            let local = format!("{}/{}", names.prefix(), route.topic);
            let key = format!("{}/{}", config.key, route.topic);
            match route.direction {
                Direction::Send => {
                    let small = !matches!(
                        route.kind,
                        MessageKind::RgbdFrame | MessageKind::InpaintedFrame
                    );
                    // Small messages (goals, targets, states) jump the frames' queue; every
                    // message goes at once (express), and a full queue drops, never blocks.
                    let publisher = session
                        .declare_publisher(key.clone())
                        .congestion_control(CongestionControl::Drop)
                        .priority(if small {
                            Priority::InteractiveHigh
                        } else {
                            Priority::Data
                        })
                        .express(true)
                        .wait()
                        .map_err(declare_error(&key))?;
                    let mut out = outbound(stage, route, &local, publisher, config.codec)?;
                    if !small {
                        let since = Arc::new(AtomicU64::new(0));
                        let acked = since.clone();
                        let acks = ack_key(&config.key, &route.topic);
                        subscribers.push(
                            session
                                .declare_subscriber(acks.clone())
                                .callback(move |_| acked.store(0, Ordering::Release))
                                .wait()
                                .map_err(declare_error(&acks))?,
                        );
                        out.pace(since);
                    }
                    outgoing.push(out);
                }
                Direction::Receive => {
                    let slot = {
                        let mut slots = pending.lock().unwrap_or_else(PoisonError::into_inner);
                        slots.push(Pending::default());
                        slots.len() - 1
                    };
                    let (slots, waker) = (pending.clone(), waker.clone());
                    let frames = matches!(
                        route.kind,
                        MessageKind::RgbdFrame | MessageKind::InpaintedFrame
                    );
                    // A frame is acknowledged on arrival, so that the sender sends the next.
                    let ack = match frames {
                        true => Some(link_publisher(&ack_key(&config.key, &route.topic))?),
                        false => None,
                    };
                    let subscriber = session
                        .declare_subscriber(key.clone())
                        .callback(move |sample| {
                            if let Some(ack) = &ack {
                                let _ = ack.put(Vec::<u8>::new()).wait();
                            }
                            {
                                let mut slots =
                                    slots.lock().unwrap_or_else(PoisonError::into_inner);
                                let p = &mut slots[slot];
                                if p.payload.replace(sample.payload().clone()).is_some() {
                                    p.replaced += 1;
                                }
                            }
                            waker.wake();
                        })
                        .wait()
                        .map_err(declare_error(&key))?;
                    subscribers.push(subscriber);
                    incoming.push((inbound(stage, route, &local)?, 0));
                }
            }
        }
        let nonce = instance_nonce();
        let (ping_key, pong_key) = (
            format!("{}/_link/ping", config.key),
            format!("{}/_link/pong", config.key),
        );
        let ping = link_publisher(&ping_key)?;
        let pong = Arc::new(link_publisher(&pong_key)?);
        // The peer's pings are answered on Zenoh's thread at once, so the round trip is the
        // link's, not this stage's wake-up.
        let answer = pong.clone();
        subscribers.push(
            session
                .declare_subscriber(ping_key.clone())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    if Ping::from_bytes(&bytes).is_some_and(|p| p.nonce != nonce) {
                        let _ = answer.put(bytes.into_owned()).wait();
                    }
                })
                .wait()
                .map_err(declare_error(&ping_key))?,
        );
        let round_trips: Arc<Mutex<RoundTrips>> = Arc::default();
        let answers = round_trips.clone();
        subscribers.push(
            session
                .declare_subscriber(pong_key.clone())
                .callback(move |sample| {
                    let Some(p) = Ping::from_bytes(&sample.payload().to_bytes()) else {
                        return;
                    };
                    if p.nonce == nonce {
                        answers
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .answer(p.sent_ns, monotonic_ns());
                    }
                })
                .wait()
                .map_err(declare_error(&pong_key))?,
        );
        let link = stage.output(&names.bridge_link(&stage.config().stage))?;
        tracing::info!(
            endpoint = %config.endpoint,
            key = %config.key,
            routes = config.routes.len(),
            "bridge up"
        );
        let node = Self {
            stage: stage.config().stage.clone(),
            endpoint: config.endpoint.clone(),
            outgoing,
            incoming,
            pending,
            round_trips,
            ping,
            nonce,
            connected: false,
            resends_left: 0,
            link,
            _subscribers: subscribers,
            _pong: pong,
            _wake: wake,
            session,
        };
        let mut wakes = Wakes::new()
            .on_external(&node._wake, BridgeInput::Remote)
            .every(PING_PERIOD, BridgeTick::Ping)
            .every(REPORT_PERIOD, BridgeTick::Report);
        for (i, out) in node.outgoing.iter().enumerate() {
            wakes = out.bind(wakes, BridgeInput::Local(i));
        }
        Ok((node, wakes))
    }

    /// Publishes every payload waiting from the peer.
    fn deliver_pending(&mut self) -> Result<Handled, BridgeError> {
        let waiting: Vec<(Option<ZBytes>, u64)> = {
            let mut slots = self.pending.lock().unwrap_or_else(PoisonError::into_inner);
            slots
                .iter_mut()
                .map(|p| (p.payload.take(), p.replaced))
                .collect()
        };
        let mut items = 0;
        for ((payload, replaced), (incoming, seen_replaced)) in
            waiting.into_iter().zip(self.incoming.iter_mut())
        {
            *seen_replaced = replaced;
            if let Some(payload) = payload {
                incoming.deliver(&payload.to_bytes())?;
                items += 1;
            }
        }
        Ok(match items {
            0 => Handled::Idle,
            n => Handled::Processed {
                sequence: monotonic_ns(),
                items: n,
            },
        })
    }

    fn on_ping(&mut self) -> Result<Handled, BridgeError> {
        let now = monotonic_ns();
        let ping = Ping {
            nonce: self.nonce,
            sent_ns: now,
        };
        self.ping
            .put(ping.to_bytes().to_vec())
            .wait()
            .map_err(|e| BridgeError::Put {
                key: self.ping.key_expr().to_string(),
                why: e.to_string(),
            })?;
        let connected = self
            .round_trips
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .connected(now, Duration::from_secs_f64(BRIDGE_LINK_TIMEOUT_S));
        if connected != self.connected {
            self.connected = connected;
            if connected {
                tracing::info!(endpoint = %self.endpoint, "peer bridge answers");
                // Twice: the first answer may come before the peer's subscriptions reach
                // this side.
                self.resends_left = 2;
            } else {
                tracing::warn!(endpoint = %self.endpoint, "peer bridge silent: link lost");
            }
        }
        if self.resends_left > 0 {
            self.resends_left -= 1;
            for out in &mut self.outgoing {
                out.resend()?;
            }
        }
        Ok(Handled::Idle)
    }

    /// The link report as it stands.
    pub fn report(&self) -> BridgeLink {
        let rt = self
            .round_trips
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let mut link = BridgeLink {
            stamp_ns: monotonic_ns(),
            stage: Text64::new(&self.stage),
            endpoint: Text64::new(&self.endpoint.to_string()),
            connected: u32::from(self.connected),
            rtt_last_us: rt.last_us().unwrap_or(0.0),
            rtt_p50_us: rt.p50_us().unwrap_or(0.0),
            pongs: rt.answers,
            ..Default::default()
        };
        let topics = self.outgoing.iter().map(|o| o.report()).chain(
            self.incoming
                .iter()
                .map(|(i, replaced)| i.report(*replaced)),
        );
        for (slot, topic) in link.topics.iter_mut().zip(topics) {
            *slot = topic;
            link.topic_count += 1;
        }
        link
    }

    /// The Zenoh session (its id in logs and tests).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
}

type MakeOutgoing = fn(
    &Stage,
    &Route,
    &str,
    zenoh::pubsub::Publisher<'static>,
    FrameCodec,
) -> Result<Box<dyn Outgoing>, StageError>;

fn outbound(
    stage: &Stage,
    route: &Route,
    local: &str,
    publisher: zenoh::pubsub::Publisher<'static>,
    codec: FrameCodec,
) -> Result<Box<dyn Outgoing>, StageError> {
    fn make<T: WireMessage>(
        stage: &Stage,
        route: &Route,
        local: &str,
        publisher: zenoh::pubsub::Publisher<'static>,
        codec: FrameCodec,
    ) -> Result<Box<dyn Outgoing>, StageError> {
        Ok(Box::new(Outbound::<T> {
            topic: route.topic.clone(),
            input: stage.input(local)?,
            publisher,
            codec,
            // The goal is state: a peer that (re)connects needs the running one. Frames,
            // targets and states are streams: a resent one would be stale or a duplicate.
            resendable: route.kind == MessageKind::TaskGoal,
            last: None,
            counts: Counts::default(),
            unmatched: 0,
            held_back: 0,
            in_flight_since: None,
        }))
    }
    let make: MakeOutgoing = match route.kind {
        MessageKind::RgbdFrame => make::<RgbdFrame>,
        MessageKind::InpaintedFrame => make::<InpaintedFrame>,
        MessageKind::PixelTarget => make::<PixelTarget>,
        MessageKind::PointTarget => make::<PointTarget>,
        MessageKind::RobotState => make::<RobotState>,
        MessageKind::TaskGoal => make::<TaskGoal>,
        MessageKind::TaskStatus => make::<TaskStatus>,
        MessageKind::StageHealth => make::<StageHealth>,
    };
    make(stage, route, local, publisher, codec)
}

fn inbound(stage: &Stage, route: &Route, local: &str) -> Result<Box<dyn Incoming>, StageError> {
    fn make<T: WireMessage>(
        stage: &Stage,
        route: &Route,
        local: &str,
    ) -> Result<Box<dyn Incoming>, StageError> {
        Ok(Box::new(Inbound::<T> {
            topic: route.topic.clone(),
            output: stage.output(local)?,
            scratch: bytemuck::zeroed_box::<T>(),
            counts: Counts::default(),
        }))
    }
    match route.kind {
        MessageKind::RgbdFrame => make::<RgbdFrame>(stage, route, local),
        MessageKind::InpaintedFrame => make::<InpaintedFrame>(stage, route, local),
        MessageKind::PixelTarget => make::<PixelTarget>(stage, route, local),
        MessageKind::PointTarget => make::<PointTarget>(stage, route, local),
        MessageKind::RobotState => make::<RobotState>(stage, route, local),
        MessageKind::TaskGoal => make::<TaskGoal>(stage, route, local),
        MessageKind::TaskStatus => make::<TaskStatus>(stage, route, local),
        MessageKind::StageHealth => make::<StageHealth>(stage, route, local),
    }
}

impl Node for BridgeStage {
    type Input = BridgeInput;
    type Tick = BridgeTick;
    type Error = BridgeError;

    fn on_input(&mut self, input: BridgeInput) -> Result<Handled, BridgeError> {
        match input {
            BridgeInput::Local(i) => match self.outgoing.get_mut(i) {
                Some(out) => Ok(out.forward()?.map_or(Handled::Idle, Handled::one)),
                None => Ok(Handled::Idle),
            },
            BridgeInput::Remote => self.deliver_pending(),
        }
    }

    fn on_tick(&mut self, tick: BridgeTick) -> Result<Handled, BridgeError> {
        match tick {
            BridgeTick::Ping => self.on_ping(),
            BridgeTick::Report => {
                let report = self.report();
                self.link.send(&report)?;
                Ok(Handled::Idle)
            }
        }
    }

    fn dropped(&self) -> u64 {
        self.outgoing.iter().map(|o| o.skipped()).sum::<u64>()
            + self.incoming.iter().map(|(_, r)| r).sum::<u64>()
    }
}
