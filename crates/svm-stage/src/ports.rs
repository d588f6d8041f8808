//! Publishers and subscribers of a stage: samples written in place into loaned shared
//! memory, the event that wakes a topic's subscribers, and the topic settings every process
//! opens a topic with.

use std::cell::Cell;
use std::fmt::Debug;
use std::rc::Rc;

use bytemuck::Pod;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use shm_types::{zeroed_in_place, ServiceNames};

use crate::StageError;

/// Buffering of a topic, the same in every process that opens it (iceoryx2 refuses to open a
/// service with incompatible settings).
fn is_large<T>() -> bool {
    size_of::<T>() > 64 * 1024
}

type TopicFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

pub(crate) fn open_topic<T: Debug + ZeroCopySend + Pod>(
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
    pub(crate) publisher: Rc<Publisher<ipc::Service, T, ()>>,
    pub(crate) notifier: Notifier<ipc::Service>,
    pub(crate) service: String,
    pub(crate) sent: u64,
    /// Shared with the stage: false while the instance is in standby.
    pub(crate) active: Rc<Cell<bool>>,
    /// Where `fill` writes in standby, so that the stage does its real work without sending.
    pub(crate) scratch: Option<Box<T>>,
    pub(crate) withheld: u64,
}

impl<T: Debug + ZeroCopySend + Pod + 'static> Output<T> {
    /// Sends a copy of `value` ([`Output::publish`] for a message that is already built).
    pub fn send(&mut self, value: &T) -> Result<(), StageError> {
        self.publish(|slot| *slot = *value)
    }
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

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Samples sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Delivers the topic's history to subscribers that joined since the last send. The
    /// stage runtime does this for every output on each heartbeat; a publisher used outside
    /// [`crate::Stage::run_node`] calls it itself.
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
    pub(crate) subscriber: Subscriber<ipc::Service, T, ()>,
    /// Shared with the [`crate::Wakes`] that the input wakes a node through.
    pub(crate) listener: Rc<Listener<ipc::Service>>,
    pub(crate) service: String,
    pub(crate) skipped: Cell<u64>,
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

    /// The listener its publishers notify.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    pub(crate) fn shared_listener(&self) -> Rc<Listener<ipc::Service>> {
        self.listener.clone()
    }

    /// Samples dropped by [`Input::latest`] because a newer one was waiting.
    pub fn skipped(&self) -> u64 {
        self.skipped.get()
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }
}
