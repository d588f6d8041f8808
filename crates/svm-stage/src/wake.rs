//! Wakes from outside iceoryx2: a network library's callback threads hand data to a stage and
//! wake its WaitSet through an iceoryx2 event, so that the stage still blocks in one place.
//!
//! iceoryx2's `ipc` ports are not `Send`, so a callback thread cannot notify through the
//! stage's own node. An [`ExternalWaker`] (cloneable, `Send + Sync`) passes each wake over a
//! channel of one to a thread that owns a node and a notifier of its own; the stage's
//! WaitSet waits on the [`ExternalWake`] listener like on any input.

use std::rc::Rc;
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use crate::stage::Stage;
use crate::StageError;

/// Wakes a stage from any thread; wakes while one is pending merge into it.
#[derive(Clone, Debug)]
pub struct ExternalWaker {
    wakes: Sender<()>,
}

impl ExternalWaker {
    /// Wakes the stage (never blocks: a wake already pending covers this one).
    pub fn wake(&self) {
        match self.wakes.try_send(()) {
            Ok(()) | Err(TrySendError::Full(())) => {}
            // The stage is gone; nothing to wake.
            Err(TrySendError::Disconnected(())) => {}
        }
    }
}

/// The stage's side of an external wake: the listener its WaitSet attaches
/// ([`crate::Wakes::on_external`]), and the notifying thread, which ends once every
/// [`ExternalWaker`] is dropped.
pub struct ExternalWake {
    pub(crate) listener: Rc<Listener<ipc::Service>>,
    service: String,
    notifier_thread: Option<JoinHandle<()>>,
}

impl ExternalWake {
    /// The event service the wakes arrive on.
    pub fn service(&self) -> &str {
        &self.service
    }
}

impl Drop for ExternalWake {
    fn drop(&mut self) {
        // The thread ends when the last waker is dropped; the wakers may outlive this (held
        // by a library's callbacks), so it is not joined.
        drop(self.notifier_thread.take());
    }
}

impl Stage {
    /// An external wake named `name`: the waker for other threads and the wake the stage
    /// waits on. The event service is private to this process (its name carries the pid).
    pub fn external_wake(&self, name: &str) -> Result<(ExternalWaker, ExternalWake), StageError> {
        let service = format!(
            "{}/{}/wake/{name}-{}",
            self.names().prefix(),
            self.config().stage,
            std::process::id()
        );
        let listener = open_event(self.node(), &service)?
            .listener_builder()
            .create()
            .map_err(|e| StageError::Port {
                service: service.clone(),
                message: format!("{e:?}"),
            })?;
        let (wakes, received) = crossbeam_channel::bounded(1);
        let config = self.iceoryx_config().clone();
        let node_name = format!("{}-{}-wake", self.names().prefix(), self.config().stage);
        // The notifier is created in its thread (ports are not `Send`); its errors come back
        // before this returns.
        let (ready, started) = crossbeam_channel::bounded(1);
        let thread_service = service.clone();
        let notifier_thread = std::thread::Builder::new()
            .name(format!("wake-{name}"))
            .spawn(move || notify_each(&config, &node_name, &thread_service, &received, &ready))
            .map_err(|e| StageError::Port {
                service: service.clone(),
                message: format!("cannot start the wake thread: {e}"),
            })?;
        match started.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => {
                return Err(StageError::Port {
                    service,
                    message: "the wake thread ended before it was ready".into(),
                })
            }
        }
        Ok((
            ExternalWaker { wakes },
            ExternalWake {
                listener: Rc::new(listener),
                service,
                notifier_thread: Some(notifier_thread),
            },
        ))
    }
}

fn open_event(
    node: &Node<ipc::Service>,
    service: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, StageError> {
    let error = |message: String| StageError::Service {
        service: service.to_string(),
        message,
    };
    let name: ServiceName = service
        .try_into()
        .map_err(|e| error(format!("invalid service name: {e:?}")))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(2)
        .max_listeners(2)
        .max_nodes(4)
        .open_or_create()
        .map_err(|e| error(format!("{e:?}")))
}

/// The wake thread: its own node and notifier, one notification per received wake.
fn notify_each(
    config: &Config,
    node_name: &str,
    service: &str,
    received: &Receiver<()>,
    ready: &Sender<Result<(), StageError>>,
) {
    let setup = (|| {
        let port_error = |message: String| StageError::Port {
            service: service.to_string(),
            message,
        };
        let name: NodeName = node_name
            .try_into()
            .map_err(|e| port_error(format!("invalid node name: {e:?}")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(config)
            // Signals are the stage's main thread's to handle.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| port_error(format!("{e:?}")))?;
        let notifier = open_event(&node, service)?
            .notifier_builder()
            .create()
            .map_err(|e| port_error(format!("{e:?}")))?;
        Ok((node, notifier))
    })();
    let (_node, notifier) = match setup {
        Ok(ports) => {
            let _ = ready.send(Ok(()));
            ports
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    while received.recv().is_ok() {
        if let Err(e) = notifier.notify() {
            tracing::warn!(service, "external wake lost: {e:?}");
        }
    }
}
