//! A running stage: its iceoryx2 node, service names, heartbeat and the supervisor's control
//! input.

use std::cell::{Cell, RefCell};
use std::fmt::Debug;
use std::rc::Rc;

use bytemuck::Pod;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use shm_types::{
    monotonic_ns, ServiceNames, StageCommand, StageControl, StageHealth, StageState, Text64,
};

use crate::node::HealthStats;
use crate::ports::{open_topic, Input, Output};
use crate::{clean_dead_nodes, iceoryx_config, StageConfig, StageError, StartMode};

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
    publishers: RefCell<Vec<Rc<dyn UpdateConnections>>>,
    /// Processing statistics of the heartbeat; the runtime records every handler's time.
    pub(crate) stats: HealthStats,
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
            publishers: RefCell::default(),
            stats: HealthStats::default(),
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

    /// The service names of this stage's pipeline.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// What the stage was started with.
    pub fn config(&self) -> &StageConfig {
        &self.config
    }

    /// The iceoryx2 config of the stage's domain.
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
            listener: Rc::new(listener),
            service: service.to_string(),
            skipped: Cell::new(0),
        })
    }

    /// Publishes one heartbeat now: what the statistics say, and the mode (standby shows as
    /// such).
    pub fn heartbeat(&mut self) -> Result<(), StageError> {
        let (p50, p99) = self.stats.percentiles();
        let state = if self.active.get() {
            StageState::Running
        } else {
            StageState::Standby
        };
        let (stats, config) = (&self.stats, &self.config);
        self.health.publish(|h| {
            h.stamp_ns = monotonic_ns();
            h.stage = Text64::new(&config.stage);
            h.backend = Text64::new(&config.backend);
            h.pid = std::process::id();
            h.state = state.code();
            h.last_sequence = stats.last_sequence;
            h.processed = stats.processed;
            h.dropped = stats.dropped;
            h.processing_p50_us = p50;
            h.processing_p99_us = p99;
            h.wakes = stats.wakes;
        })
    }

    /// Applies the supervisor's pending commands for this instance (addressed by pid); on a
    /// change of mode the heartbeat that shows it goes out at once (the supervisor waits for
    /// it).
    pub(crate) fn on_control(&mut self) -> Result<(), StageError> {
        let pid = std::process::id();
        let (active, stage) = (&self.active, self.config.stage.as_str());
        let before = active.get();
        self.control.drain(|c| {
            if c.pid != pid {
                return;
            }
            match StageCommand::try_from(c.command) {
                Ok(StageCommand::Activate) => active.set(true),
                Ok(StageCommand::Standby) => active.set(false),
                Err(e) => tracing::warn!(stage, "control command ignored: {e}"),
            }
        })?;
        if active.get() == before {
            return Ok(());
        }
        if active.get() {
            tracing::info!(stage, "activated: publishing");
        } else {
            tracing::info!(stage, "standby: publishing nothing");
        }
        self.heartbeat()
    }

    /// The control input's listener, which the run loop waits on.
    pub(crate) fn control_listener(&self) -> Rc<iceoryx2::port::listener::Listener<ipc::Service>> {
        self.control.shared_listener()
    }

    /// Delivers every output's history to new subscribers, then publishes the heartbeat.
    pub(crate) fn on_heartbeat(&mut self) -> Result<(), StageError> {
        for publisher in self.publishers.borrow().iter() {
            // A failed update is retried on the next heartbeat; sending reports it.
            let _ = publisher.update_connections();
        }
        self.heartbeat()
    }
}
