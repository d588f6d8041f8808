//! The stage runtime every SVM process uses: the iceoryx2 node and ports from config,
//! event-driven waiting on a WaitSet (never a busy loop), samples written in place, the
//! `StageHealth` heartbeat, tracing setup, clean shutdown on SIGTERM/SIGINT and dead-node
//! cleanup at start, and the supervisor's hand-over protocol: an instance started with
//! `--start standby` runs its handlers on live inputs but sends nothing until the supervisor
//! tells it (by pid, on `<stage>/control`) to activate. Stages hold only their own logic; no
//! stage copies this boilerplate.

use std::cell::Cell;
use std::collections::VecDeque;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Duration;

use bytemuck::Pod;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::waitset::WaitSetRunResult;
use shm_types::{
    monotonic_ns, zeroed_in_place, ServiceNames, StageControl, StageHealth, Text64,
    STAGE_CONTROL_ACTIVATE, STAGE_CONTROL_STANDBY, STAGE_STATE_STANDBY,
};

/// How an instance starts: publishing at once, or in standby until the supervisor activates
/// it (the new instance of a make-before-break hot swap).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StartMode {
    #[default]
    Active,
    Standby,
}

/// Where and as whom a stage runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StageConfig {
    /// Stage name, e.g. `camera`.
    pub stage: String,
    /// Backend name, e.g. `sim`.
    pub backend: String,
    /// Service-name prefix (`svm` by default); two pipelines with different prefixes do not
    /// see each other.
    pub prefix: String,
    /// iceoryx2 domain: the prefix of every shared-memory file (empty: iceoryx2's default).
    /// Tests use a private domain so that cleaning up never touches another pipeline.
    pub domain: String,
    /// An iceoryx2 config file (`config/iceoryx2.toml`); `None` for iceoryx2's defaults. The
    /// domain, when set, overrides the file's `global.prefix`.
    pub iceoryx2_config: Option<PathBuf>,
    pub heartbeat_period: Duration,
    pub start: StartMode,
}

impl StageConfig {
    pub fn new(stage: &str, backend: &str) -> Self {
        Self {
            stage: stage.to_string(),
            backend: backend.to_string(),
            prefix: ServiceNames::DEFAULT_PREFIX.to_string(),
            domain: String::new(),
            iceoryx2_config: None,
            heartbeat_period: Duration::from_millis(200),
            start: StartMode::Active,
        }
    }
}

/// The command-line options every stage binary takes; the supervisor passes them from the
/// pipeline config. Stages flatten this into their own `clap` arguments.
#[derive(clap::Args, Clone, Debug, PartialEq, Eq)]
pub struct StageArgs {
    /// Service-name prefix.
    #[arg(long, default_value = ServiceNames::DEFAULT_PREFIX)]
    pub prefix: String,
    /// iceoryx2 domain (shared-memory file prefix); empty for the config file's or the default.
    #[arg(long, default_value = "")]
    pub domain: String,
    /// iceoryx2 config file (TOML, as `config/iceoryx2.toml`).
    #[arg(long)]
    pub iceoryx2_config: Option<PathBuf>,
    /// `standby`: process inputs but publish nothing until the supervisor activates this
    /// instance (hot swap).
    #[arg(long, value_enum, default_value_t = StartMode::Active)]
    pub start: StartMode,
}

impl StageArgs {
    /// The stage config of `stage` running `backend`.
    pub fn config(&self, stage: &str, backend: &str) -> StageConfig {
        StageConfig {
            prefix: self.prefix.clone(),
            domain: self.domain.clone(),
            iceoryx2_config: self.iceoryx2_config.clone(),
            start: self.start,
            ..StageConfig::new(stage, backend)
        }
    }
}

/// Why a stage could not start, open a port, send or wait.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("iceoryx2 domain `{domain}`: {message}")]
    Domain { domain: String, message: String },
    #[error("iceoryx2 config file `{}`: {message}", path.display())]
    ConfigFile { path: PathBuf, message: String },
    #[error("cannot create the iceoryx2 node of stage `{stage}`: {message}")]
    Node { stage: String, message: String },
    #[error("cannot open service `{service}`: {message}")]
    Service { service: String, message: String },
    #[error("cannot create a port on `{service}`: {message}")]
    Port { service: String, message: String },
    #[error("cannot publish on `{service}`: {message}")]
    Send { service: String, message: String },
    #[error("cannot receive from `{service}`: {message}")]
    Receive { service: String, message: String },
    #[error("the stage's WaitSet failed: {0}")]
    WaitSet(String),
}

/// The iceoryx2 config of a domain: iceoryx2's defaults, or `file` when given, with the
/// domain (when not empty) as `global.prefix`.
pub fn iceoryx_config(domain: &str, file: Option<&Path>) -> Result<Config, StageError> {
    let mut config = match file {
        None => Config::default(),
        Some(path) => load_iceoryx_config(path)?,
    };
    if !domain.is_empty() {
        config.global.prefix = domain.try_into().map_err(|e| StageError::Domain {
            domain: domain.to_string(),
            message: format!("not a valid file-name prefix: {e:?}"),
        })?;
    }
    Ok(config)
}

/// Reads an iceoryx2 config file. iceoryx2's own loader reports errors through its log only,
/// so the file is parsed here to name the offending key.
fn load_iceoryx_config(path: &Path) -> Result<Config, StageError> {
    let error = |message: String| StageError::ConfigFile {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| error(e.to_string()))?;
    toml::from_str::<Config>(&text).map_err(|e| error(e.to_string()))
}

/// Removes the shared-memory resources of dead nodes of `domain` (a crashed stage leaves
/// them behind). Returns how many dead nodes were cleaned.
pub fn clean_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Sets up `tracing` for a stage process: `RUST_LOG` or `info`, to stderr (the supervisor
/// prefixes each line with the stage name).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// Buffering of a topic, the same in every process that opens it (iceoryx2 refuses to open a
/// service with incompatible settings).
fn is_large<T>() -> bool {
    size_of::<T>() > 64 * 1024
}

type TopicFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn open_topic<T: Debug + ZeroCopySend + Pod>(
    node: &Node<ipc::Service>,
    service: &str,
) -> Result<(TopicFactory<T>, EventFactory), StageError> {
    let name: ServiceName = service.try_into().map_err(|e| StageError::Service {
        service: service.to_string(),
        message: format!("invalid service name: {e:?}"),
    })?;
    // Frames: a short buffer (a slow subscriber sees the newest frames); small messages: a
    // longer one. History 1 lets a late joiner get the last goal, state or world at once.
    let (buffer, history) = if is_large::<T>() { (2, 1) } else { (16, 1) };
    let topic = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(buffer)
        .history_size(history)
        .enable_safe_overflow(true)
        .max_publishers(4)
        .max_subscribers(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| StageError::Service {
            service: service.to_string(),
            message: format!("{e:?}"),
        })?;
    let event_service = ServiceNames::event_for(service);
    let event_name: ServiceName =
        event_service
            .as_str()
            .try_into()
            .map_err(|e| StageError::Service {
                service: event_service.clone(),
                message: format!("invalid service name: {e:?}"),
            })?;
    let event = node
        .service_builder(&event_name)
        .event()
        .max_notifiers(4)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| StageError::Service {
            service: event_service,
            message: format!("{e:?}"),
        })?;
    Ok((topic, event))
}

/// A publisher that writes samples in place and wakes the topic's subscribers.
pub struct Output<T: Debug + ZeroCopySend + Pod + 'static> {
    /// Shared with the stage, which updates its connections on every heartbeat.
    publisher: Rc<Publisher<ipc::Service, T, ()>>,
    notifier: Notifier<ipc::Service>,
    service: String,
    sent: u64,
    /// Shared with the stage: false while the instance is in standby.
    active: Rc<Cell<bool>>,
    /// Where `fill` writes in standby, so that the stage does its real work without sending.
    scratch: Option<Box<T>>,
    withheld: u64,
}

impl<T: Debug + ZeroCopySend + Pod + 'static> Output<T> {
    /// Loans a sample, zeroes it in place, lets `fill` write it, sends it and notifies. In
    /// standby `fill` writes a private buffer and nothing is sent.
    pub fn publish(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), StageError> {
        if !self.active.get() {
            let scratch = self.scratch.get_or_insert_with(bytemuck::zeroed_box::<T>);
            bytemuck::bytes_of_mut(&mut **scratch).fill(0);
            fill(scratch);
            self.withheld += 1;
            return Ok(());
        }
        let send_error = |message: String| StageError::Send {
            service: self.service.clone(),
            message,
        };
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| send_error(format!("{e:?}")))?;
        fill(zeroed_in_place(sample.payload_mut()));
        // SAFETY: `zeroed_in_place` initialised every byte of the payload (a valid `T`, since
        // `T: Pod`) before `fill` wrote it.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| send_error(format!("{e:?}")))?;
        self.notifier
            .notify()
            .map_err(|e| send_error(format!("notify: {e:?}")))?;
        self.sent += 1;
        Ok(())
    }

    pub fn service(&self) -> &str {
        &self.service
    }

    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Delivers the topic's history to subscribers that joined since the last send. The
    /// stage runtime does this for every output on each heartbeat; a publisher used outside
    /// [`Stage::run`] calls it itself.
    pub fn update_connections(&self) -> Result<(), StageError> {
        self.publisher
            .update_connections()
            .map_err(|e| StageError::Send {
                service: self.service.clone(),
                message: format!("update connections: {e:?}"),
            })
    }

    /// Samples written but not sent because the instance was in standby.
    pub fn withheld(&self) -> u64 {
        self.withheld
    }
}

/// A subscriber with the listener that wakes the stage when data arrives.
pub struct Input<T: Debug + ZeroCopySend + Pod + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    service: String,
    skipped: std::cell::Cell<u64>,
}

impl<T: Debug + ZeroCopySend + Pod + 'static> Input<T> {
    /// The newest sample waiting, dropping older ones (counted in [`Input::skipped`]).
    pub fn latest(&self) -> Result<Option<Sample<ipc::Service, T, ()>>, StageError> {
        let mut newest = None;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    if newest.is_some() {
                        self.skipped.set(self.skipped.get() + 1);
                    }
                    newest = Some(sample);
                }
                Ok(None) => return Ok(newest),
                Err(e) => {
                    return Err(StageError::Receive {
                        service: self.service.clone(),
                        message: format!("{e:?}"),
                    })
                }
            }
        }
    }

    /// Every sample waiting, oldest first.
    pub fn drain(&self, mut each: impl FnMut(&T)) -> Result<usize, StageError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    each(&sample);
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(StageError::Receive {
                        service: self.service.clone(),
                        message: format!("{e:?}"),
                    })
                }
            }
        }
    }

    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Samples dropped by [`Input::latest`] because a newer one was waiting.
    pub fn skipped(&self) -> u64 {
        self.skipped.get()
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// What woke the stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wake {
    /// Data arrived on the input at this index of `run`'s `inputs`.
    Input(usize),
    /// The interval at this index of `run`'s `ticks` elapsed.
    Tick(usize),
}

/// Whether the stage goes on after a wake.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Why [`Stage::run`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// SIGTERM or SIGINT.
    Signal,
    /// The handler returned [`Flow::Stop`].
    Requested,
}

/// Processing statistics reported in the heartbeat.
#[derive(Debug, Default)]
pub struct HealthStats {
    /// Input and tick events handled (counted by the runtime).
    pub wakes: u64,
    pub processed: u64,
    pub dropped: u64,
    pub last_sequence: u64,
    recent_us: VecDeque<f32>,
}

impl HealthStats {
    /// Records one processed item and how long it took.
    pub fn record(&mut self, sequence: u64, took: Duration) {
        self.processed += 1;
        self.last_sequence = sequence;
        if self.recent_us.len() == 256 {
            self.recent_us.pop_front();
        }
        self.recent_us.push_back(took.as_secs_f32() * 1e6);
    }

    /// p50 and p99 of the recent processing times (µs).
    pub fn percentiles(&self) -> (f32, f32) {
        if self.recent_us.is_empty() {
            return (0.0, 0.0);
        }
        let mut v: Vec<f32> = self.recent_us.iter().copied().collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let at = |p: f32| v[((v.len() - 1) as f32 * p).round() as usize];
        (at(0.5), at(0.99))
    }
}

fn publish_heartbeat(
    health: &mut Output<StageHealth>,
    stats: &HealthStats,
    config: &StageConfig,
    state: u32,
    active: bool,
) -> Result<(), StageError> {
    let (p50, p99) = stats.percentiles();
    let state = if active { state } else { STAGE_STATE_STANDBY };
    health.publish(|h| {
        h.stamp_ns = monotonic_ns();
        h.stage = Text64::new(&config.stage);
        h.backend = Text64::new(&config.backend);
        h.pid = std::process::id();
        h.state = state;
        h.last_sequence = stats.last_sequence;
        h.processed = stats.processed;
        h.dropped = stats.dropped;
        h.processing_p50_us = p50;
        h.processing_p99_us = p99;
        h.wakes = stats.wakes;
    })
}

/// Heartbeat states.
pub use shm_types::{
    STAGE_STATE_RUNNING as STATE_RUNNING, STAGE_STATE_WARMING_UP as STATE_WARMING_UP,
};

/// A running stage: node, names, heartbeat, the supervisor's control input.
pub struct Stage {
    config: StageConfig,
    iceoryx: Config,
    node: Node<ipc::Service>,
    names: ServiceNames,
    health: Output<StageHealth>,
    control: Input<StageControl>,
    /// False in standby; every output of this stage reads it.
    active: Rc<Cell<bool>>,
    /// Every publisher of the stage. iceoryx2 delivers a topic's history to a new subscriber
    /// only when the publisher next sends or updates its connections; a restarted stage must
    /// get the last goal or target even when nothing new is sent, so each heartbeat updates
    /// them all.
    publishers: std::cell::RefCell<Vec<Rc<dyn UpdateConnections>>>,
    pub stats: HealthStats,
    pub state: u32,
}

/// Applies the supervisor's commands for this instance; true when the mode changed.
fn apply_control(
    control: &Input<StageControl>,
    active: &Cell<bool>,
    stage: &str,
) -> Result<bool, StageError> {
    let pid = std::process::id();
    let before = active.get();
    control.drain(|c| {
        if c.pid != pid {
            return;
        }
        match c.command {
            STAGE_CONTROL_ACTIVATE => active.set(true),
            STAGE_CONTROL_STANDBY => active.set(false),
            other => tracing::warn!(stage, command = other, "unknown control command ignored"),
        }
    })?;
    let changed = active.get() != before;
    if changed {
        if active.get() {
            tracing::info!(stage, "activated: publishing");
        } else {
            tracing::info!(stage, "standby: publishing nothing");
        }
    }
    Ok(changed)
}

impl Stage {
    /// Cleans dead nodes of the domain, creates the node and the heartbeat publisher.
    pub fn start(config: StageConfig) -> Result<Self, StageError> {
        let iceoryx = iceoryx_config(&config.domain, config.iceoryx2_config.as_deref())?;
        let cleaned = clean_dead_nodes(&iceoryx);
        if cleaned > 0 {
            tracing::info!(cleaned, "removed resources of dead iceoryx2 nodes");
        }
        let node_name: NodeName = format!("{}-{}", config.prefix, config.stage)
            .as_str()
            .try_into()
            .map_err(|e| StageError::Node {
                stage: config.stage.clone(),
                message: format!("invalid node name: {e:?}"),
            })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&iceoryx)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| StageError::Node {
                stage: config.stage.clone(),
                message: format!("{e:?}"),
            })?;
        let names = ServiceNames::new(&config.prefix);
        // The heartbeat is always sent: the supervisor watches standby instances too.
        let health = Self::make_output(&node, &names.health(&config.stage), Rc::default())?;
        health.active.set(true);
        let control = Self::make_input(&node, &names.stage_control(&config.stage))?;
        let active = Rc::new(Cell::new(config.start == StartMode::Active));
        if !active.get() {
            tracing::info!(stage = %config.stage, "starting in standby: publishing nothing until activated");
        }
        Ok(Self {
            config,
            iceoryx,
            node,
            names,
            health,
            control,
            active,
            publishers: std::cell::RefCell::default(),
            stats: HealthStats::default(),
            state: STATE_RUNNING,
        })
    }

    /// False while this instance is in standby.
    pub fn is_active(&self) -> bool {
        self.active.get()
    }

    fn make_output<T: Debug + ZeroCopySend + Pod + 'static>(
        node: &Node<ipc::Service>,
        service: &str,
        active: Rc<Cell<bool>>,
    ) -> Result<Output<T>, StageError> {
        let (topic, event) = open_topic::<T>(node, service)?;
        let port_error = |message: String| StageError::Port {
            service: service.to_string(),
            message,
        };
        let publisher = Rc::new(
            topic
                .publisher_builder()
                .create()
                .map_err(|e| port_error(format!("{e:?}")))?,
        );
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| port_error(format!("{e:?}")))?;
        Ok(Output {
            publisher,
            notifier,
            service: service.to_string(),
            sent: 0,
            active,
            scratch: None,
            withheld: 0,
        })
    }

    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    pub fn config(&self) -> &StageConfig {
        &self.config
    }

    pub fn iceoryx_config(&self) -> &Config {
        &self.iceoryx
    }

    /// The iceoryx2 node, for services the runtime does not wrap (the supervisor's
    /// request-response control service).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// A publisher on `service`.
    pub fn output<T: Debug + ZeroCopySend + Pod + 'static>(
        &self,
        service: &str,
    ) -> Result<Output<T>, StageError> {
        let output = Self::make_output(&self.node, service, self.active.clone())?;
        self.publishers
            .borrow_mut()
            .push(output.publisher.clone() as Rc<dyn UpdateConnections>);
        Ok(output)
    }

    /// A subscriber on `service`.
    pub fn input<T: Debug + ZeroCopySend + Pod + 'static>(
        &self,
        service: &str,
    ) -> Result<Input<T>, StageError> {
        Self::make_input(&self.node, service)
    }

    fn make_input<T: Debug + ZeroCopySend + Pod + 'static>(
        node: &Node<ipc::Service>,
        service: &str,
    ) -> Result<Input<T>, StageError> {
        let (topic, event) = open_topic::<T>(node, service)?;
        let port_error = |message: String| StageError::Port {
            service: service.to_string(),
            message,
        };
        let subscriber = topic
            .subscriber_builder()
            .create()
            .map_err(|e| port_error(format!("{e:?}")))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| port_error(format!("{e:?}")))?;
        Ok(Input {
            subscriber,
            listener,
            service: service.to_string(),
            skipped: std::cell::Cell::new(0),
        })
    }

    /// Publishes one heartbeat now.
    pub fn heartbeat(&mut self) -> Result<(), StageError> {
        publish_heartbeat(
            &mut self.health,
            &self.stats,
            &self.config,
            self.state,
            self.active.get(),
        )
    }

    /// [`Stage::run`] for a handler that fails rather than stops: the loop runs until
    /// SIGTERM/SIGINT or the handler's first error. The outer result is the runtime's, the
    /// inner one the handler's (`stage.run_fallible(...)??` in a binary).
    pub fn run_fallible<E>(
        &mut self,
        inputs: &[&Listener<ipc::Service>],
        ticks: &[Duration],
        mut on_wake: impl FnMut(Wake, &mut HealthStats) -> Result<(), E>,
    ) -> Result<Result<StopReason, E>, StageError> {
        let mut failure = None;
        let reason = self.run(inputs, ticks, |wake, stats| match on_wake(wake, stats) {
            Ok(()) => Flow::Continue,
            Err(e) => {
                failure = Some(e);
                Flow::Stop
            }
        })?;
        Ok(match failure {
            Some(e) => Err(e),
            None => Ok(reason),
        })
    }

    /// Waits on the inputs' listeners and the tick intervals and calls `on_wake` for each
    /// event, publishing the heartbeat on its own interval, until SIGTERM/SIGINT or
    /// [`Flow::Stop`]. Blocks in the WaitSet between events: no busy loop.
    pub fn run(
        &mut self,
        inputs: &[&Listener<ipc::Service>],
        ticks: &[Duration],
        mut on_wake: impl FnMut(Wake, &mut HealthStats) -> Flow,
    ) -> Result<StopReason, StageError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| StageError::WaitSet(format!("{e:?}")))?;
        let attach_error = |e| StageError::WaitSet(format!("attach: {e:?}"));
        let input_guards = inputs
            .iter()
            .map(|l| waitset.attach_notification(*l))
            .collect::<Result<Vec<_>, _>>()
            .map_err(attach_error)?;
        let tick_guards = ticks
            .iter()
            .map(|d| waitset.attach_interval(*d))
            .collect::<Result<Vec<_>, _>>()
            .map_err(attach_error)?;
        let heartbeat_guard = waitset
            .attach_interval(self.config.heartbeat_period)
            .map_err(attach_error)?;
        // A command sent before the WaitSet existed (history 1) is applied now.
        apply_control(&self.control, &self.active, &self.config.stage)?;
        self.heartbeat()?;

        let Stage {
            config,
            health,
            control,
            active,
            publishers,
            stats,
            state,
            ..
        } = self;
        let control: &Input<StageControl> = control;
        let control_guard = waitset
            .attach_notification(control.listener())
            .map_err(attach_error)?;
        let mut stopped = false;
        let mut failure: Option<StageError> = None;
        let result = waitset.wait_and_process(|id| {
            if id.has_event_from(&control_guard) {
                control.listener().try_wait(|_| {}).ok();
                // The supervisor waits for the heartbeat that shows the new mode: send it now.
                let sent = apply_control(control, active, &config.stage).and_then(|changed| {
                    if changed {
                        publish_heartbeat(health, stats, config, *state, active.get())
                    } else {
                        Ok(())
                    }
                });
                if let Err(e) = sent {
                    failure = Some(e);
                    return CallbackProgression::Stop;
                }
            }
            for (i, guard) in input_guards.iter().enumerate() {
                if id.has_event_from(guard) {
                    // Consume the notifications; the handler then reads the samples.
                    inputs[i].try_wait(|_| {}).ok();
                    stats.wakes += 1;
                    if on_wake(Wake::Input(i), stats) == Flow::Stop {
                        stopped = true;
                        return CallbackProgression::Stop;
                    }
                }
            }
            for (i, guard) in tick_guards.iter().enumerate() {
                if id.has_event_from(guard) {
                    stats.wakes += 1;
                    if on_wake(Wake::Tick(i), stats) == Flow::Stop {
                        stopped = true;
                        return CallbackProgression::Stop;
                    }
                }
            }
            if id.has_event_from(&heartbeat_guard) {
                for publisher in publishers.borrow().iter() {
                    // A failed update is retried on the next heartbeat; sending reports it.
                    let _ = publisher.update_connections();
                }
                if let Err(e) = publish_heartbeat(health, stats, config, *state, active.get()) {
                    failure = Some(e);
                    return CallbackProgression::Stop;
                }
            }
            CallbackProgression::Continue
        });
        if let Some(e) = failure {
            return Err(e);
        }
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                tracing::info!(stage = %config.stage, "stopping on signal");
                Ok(StopReason::Signal)
            }
            Ok(_) => {
                if !stopped {
                    tracing::warn!(stage = %config.stage, "WaitSet returned without a stop request");
                }
                Ok(StopReason::Requested)
            }
            Err(e) => Err(StageError::WaitSet(format!("{e:?}"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_config() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/iceoryx2.toml")
    }

    #[test]
    fn the_shipped_iceoryx2_config_loads_and_the_domain_overrides_its_prefix() {
        let file = iceoryx_config("", Some(&shipped_config())).expect("config/iceoryx2.toml");
        assert_eq!(
            file,
            Config::default(),
            "the shipped file documents the defaults"
        );
        let domain = iceoryx_config("svmtest_", Some(&shipped_config())).expect("domain");
        assert_eq!(domain.global.prefix.to_string(), "svmtest_");
    }

    #[test]
    fn a_malformed_iceoryx2_config_is_refused_naming_the_file_and_key() {
        let dir = std::env::temp_dir().join(format!("svm-stage-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("bad.toml");
        std::fs::write(
            &path,
            "[defaults.publish-subscribe]\nmax-subscribers = \"many\"\n",
        )
        .expect("write");
        let message = iceoryx_config("", Some(&path))
            .expect_err("refused")
            .to_string();
        assert!(message.contains("bad.toml"), "{message}");
        assert!(message.contains("max-subscribers"), "{message}");
        let missing = iceoryx_config("", Some(&dir.join("none.toml")))
            .expect_err("refused")
            .to_string();
        assert!(missing.contains("none.toml"), "{message}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
