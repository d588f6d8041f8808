//! Stages as nodes: a stage's state is a struct whose handlers the runtime calls, one per
//! named input and one per named interval, from one WaitSet loop that also publishes the
//! heartbeat and applies the supervisor's commands.

use std::collections::VecDeque;
use std::fmt::Debug;
use std::rc::Rc;
use std::time::{Duration, Instant};

use bytemuck::Pod;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::ports::Input;
use crate::stage::Stage;
use crate::StageError;

/// What a handler did with one wake.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handled {
    /// Nothing to process: no new sample, or one the node does not use now.
    Idle,
    /// `items` items processed, the newest numbered `sequence`: the runtime records the
    /// handler's time, shared among them, in the heartbeat's statistics.
    Processed {
        /// The newest item's sequence number (a frame's, a state's, a tick count).
        sequence: u64,
        /// Items processed in this call.
        items: u32,
    },
    /// The node is done: [`Stage::run_node`] returns [`StopReason::Requested`].
    Stop,
}

impl Handled {
    /// One item processed.
    pub fn one(sequence: u64) -> Self {
        Handled::Processed { sequence, items: 1 }
    }
}

/// A stage's logic as the runtime drives it. `Input` and `Tick` name what woke the node —
/// usually enums, so that a handler matches on names, never on positions — and [`Wakes`]
/// binds each name to a subscriber or an interval.
pub trait Node {
    /// The node's inputs by name.
    type Input: Copy + Debug;
    /// The node's intervals by name ([`Never`] for a node without one).
    type Tick: Copy + Debug;
    /// The handlers' error; the runtime's own errors convert into it.
    type Error: From<StageError>;

    /// Data arrived on `input`.
    fn on_input(&mut self, input: Self::Input) -> Result<Handled, Self::Error> {
        let _ = input;
        Ok(Handled::Idle)
    }

    /// The interval `tick` elapsed.
    fn on_tick(&mut self, tick: Self::Tick) -> Result<Handled, Self::Error> {
        let _ = tick;
        Ok(Handled::Idle)
    }

    /// Items dropped so far (skipped for newer ones, or unusable), for the heartbeat.
    fn dropped(&self) -> u64 {
        0
    }
}

/// No value: the input or tick type of a node that has none.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Never {}

/// What wakes a node: subscribers and intervals, each under the name the node's handler
/// receives.
pub struct Wakes<I, T> {
    inputs: Vec<(Rc<Listener<ipc::Service>>, I)>,
    ticks: Vec<(Duration, T)>,
}

impl<I: Copy, T: Copy> Default for Wakes<I, T> {
    fn default() -> Self {
        Self {
            inputs: Vec::new(),
            ticks: Vec::new(),
        }
    }
}

impl<I: Copy, T: Copy> Wakes<I, T> {
    /// Nothing wakes the node yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Data on `input` wakes the node as `name`. An input not named here is read when
    /// another wakes the node (e.g. robot states taken when a frame arrives).
    pub fn on<M: Debug + ZeroCopySend + Pod + 'static>(
        mut self,
        input: &Input<M>,
        name: I,
    ) -> Self {
        self.inputs.push((input.shared_listener(), name));
        self
    }

    /// A wake from another thread ([`crate::ExternalWaker::wake`]) wakes the node as `name`.
    pub fn on_external(mut self, wake: &crate::ExternalWake, name: I) -> Self {
        self.inputs.push((wake.listener.clone(), name));
        self
    }

    /// Every `period` wakes the node as `name`.
    pub fn every(mut self, period: Duration, name: T) -> Self {
        self.ticks.push((period, name));
        self
    }
}

/// Why [`Stage::run_node`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// SIGTERM or SIGINT.
    Signal,
    /// A handler returned [`Handled::Stop`].
    Requested,
}

/// Processing statistics reported in the heartbeat.
#[derive(Debug, Default)]
pub struct HealthStats {
    /// Input and tick events handled.
    pub wakes: u64,
    /// Items processed.
    pub processed: u64,
    /// Items dropped, as the node reports them.
    pub dropped: u64,
    /// The newest item's sequence number.
    pub last_sequence: u64,
    recent_us: VecDeque<f32>,
}

impl HealthStats {
    /// Records `items` processed items that took `took` together.
    pub fn record(&mut self, sequence: u64, items: u32, took: Duration) {
        let each = took.as_secs_f32() * 1e6 / items.max(1) as f32;
        for _ in 0..items {
            self.processed += 1;
            if self.recent_us.len() == 256 {
                self.recent_us.pop_front();
            }
            self.recent_us.push_back(each);
        }
        self.last_sequence = sequence;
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

/// Calls one handler, timing it into `stats`; true when the node asked to stop.
fn handle<N: Node>(
    stats: &mut HealthStats,
    node: &mut N,
    call: impl FnOnce(&mut N) -> Result<Handled, N::Error>,
) -> Result<bool, N::Error> {
    stats.wakes += 1;
    let started = Instant::now();
    let handled = call(node)?;
    stats.dropped = node.dropped();
    match handled {
        Handled::Idle => Ok(false),
        Handled::Processed { sequence, items } => {
            stats.record(sequence, items, started.elapsed());
            Ok(false)
        }
        Handled::Stop => Ok(true),
    }
}

impl Stage {
    /// Runs `node` until SIGTERM/SIGINT, a handler's [`Handled::Stop`] or its first error:
    /// blocks in a WaitSet on the inputs and intervals of `wakes`, the heartbeat's interval
    /// and the supervisor's control input — no busy loop — and calls the node's handler for
    /// each event, timing it for the heartbeat.
    pub fn run_node<N: Node>(
        &mut self,
        node: &mut N,
        wakes: &Wakes<N::Input, N::Tick>,
    ) -> Result<StopReason, N::Error> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| StageError::WaitSet(format!("{e:?}")))?;
        let attach_error = |e| StageError::WaitSet(format!("attach: {e:?}"));
        let input_guards = wakes
            .inputs
            .iter()
            .map(|(listener, _)| waitset.attach_notification(&**listener))
            .collect::<Result<Vec<_>, _>>()
            .map_err(attach_error)?;
        let tick_guards = wakes
            .ticks
            .iter()
            .map(|(period, _)| waitset.attach_interval(*period))
            .collect::<Result<Vec<_>, _>>()
            .map_err(attach_error)?;
        let heartbeat_guard = waitset
            .attach_interval(self.config().heartbeat_period)
            .map_err(attach_error)?;
        let control = self.control_listener();
        let control_guard = waitset
            .attach_notification(&*control)
            .map_err(attach_error)?;
        // A command sent before the WaitSet existed (history 1) is applied now, and the first
        // heartbeat goes out.
        self.on_control()?;
        self.heartbeat()?;

        let mut stopped = false;
        let mut failure: Option<N::Error> = None;
        let result = waitset.wait_and_process(|id| {
            let step = (|| -> Result<bool, N::Error> {
                if id.has_event_from(&control_guard) {
                    control.try_wait(|_| {}).ok();
                    self.on_control()?;
                }
                for (guard, (listener, name)) in input_guards.iter().zip(&wakes.inputs) {
                    if id.has_event_from(guard) {
                        // Consume the notifications; the handler then reads the samples.
                        listener.try_wait(|_| {}).ok();
                        if handle(&mut self.stats, node, |n| n.on_input(*name))? {
                            return Ok(true);
                        }
                    }
                }
                for (guard, (_, name)) in tick_guards.iter().zip(&wakes.ticks) {
                    if id.has_event_from(guard)
                        && handle(&mut self.stats, node, |n| n.on_tick(*name))?
                    {
                        return Ok(true);
                    }
                }
                if id.has_event_from(&heartbeat_guard) {
                    self.on_heartbeat()?;
                }
                Ok(false)
            })();
            match step {
                Ok(false) => CallbackProgression::Continue,
                Ok(true) => {
                    stopped = true;
                    CallbackProgression::Stop
                }
                Err(e) => {
                    failure = Some(e);
                    CallbackProgression::Stop
                }
            }
        });
        if let Some(e) = failure {
            return Err(e);
        }
        let stage = &self.config().stage;
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                tracing::info!(stage = %stage, "stopping on signal");
                Ok(StopReason::Signal)
            }
            Ok(_) => {
                if !stopped {
                    tracing::warn!(stage = %stage, "WaitSet returned without a stop request");
                }
                Ok(StopReason::Requested)
            }
            Err(e) => Err(StageError::WaitSet(format!("{e:?}")).into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_share_the_handlers_time_and_percentiles_follow_them() {
        let mut stats = HealthStats::default();
        stats.record(7, 2, Duration::from_micros(100));
        stats.record(9, 1, Duration::from_micros(10));
        assert_eq!((stats.processed, stats.last_sequence), (3, 9));
        let (p50, p99) = stats.percentiles();
        assert!(
            (p50 - 50.0).abs() < 0.5 && (p99 - 50.0).abs() < 0.5,
            "{p50} {p99}"
        );
        assert_eq!(HealthStats::default().percentiles(), (0.0, 0.0));
    }
}
