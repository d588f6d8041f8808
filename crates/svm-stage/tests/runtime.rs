//! Two stages on threads, in a private iceoryx2 domain: data wakes the subscriber under its
//! input's name, ticks drive the publisher, heartbeats are published with the runtime's
//! statistics, a failing handler stops the loop with its error, and nothing is left in
//! /dev/shm.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::time::Duration;

use iceoryx2::prelude::*;
use shm_types::{RobotState, StageHealth};
use svm_stage::{
    Handled, Input, Never, Node, Output, Stage, StageConfig, StageError, StopReason, Wakes,
};

fn config(stage: &str) -> StageConfig {
    let mut c = StageConfig::new(stage, "test");
    c.prefix = format!("svmtest{}", std::process::id());
    c.domain = format!("svmt{}rt_", std::process::id());
    c.heartbeat_period = Duration::from_millis(20);
    c
}

/// Publishes 60 states, one per tick, then stops.
struct Producer {
    out: Output<RobotState>,
    sent: u64,
}

#[derive(Clone, Copy, Debug)]
struct Publish;

impl Node for Producer {
    type Input = Never;
    type Tick = Publish;
    type Error = StageError;

    fn on_tick(&mut self, Publish: Publish) -> Result<Handled, StageError> {
        self.sent += 1;
        let n = self.sent;
        self.out.publish(|s| s.sequence = n)?;
        Ok(if n == 60 {
            Handled::Stop
        } else {
            Handled::one(n)
        })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ConsumerInput {
    States,
    Health,
}

#[derive(Clone, Copy, Debug)]
struct Guard;

/// Reads states in order and the producer's heartbeats, until it has both.
struct Consumer {
    states: Input<RobotState>,
    health: Input<StageHealth>,
    last: u64,
    beats: u64,
    processed_reported: u64,
}

impl Node for Consumer {
    type Input = ConsumerInput;
    type Tick = Guard;
    type Error = StageError;

    fn on_input(&mut self, input: ConsumerInput) -> Result<Handled, StageError> {
        match input {
            ConsumerInput::States => {
                if let Some(s) = self.states.latest()? {
                    assert!(s.sequence > self.last, "in order");
                    self.last = s.sequence;
                }
            }
            ConsumerInput::Health => {
                self.health.drain(|h| {
                    assert_eq!(h.stage.as_str(), "producer");
                    assert_eq!(h.pid, std::process::id());
                    self.beats += 1;
                    self.processed_reported = self.processed_reported.max(h.processed);
                })?;
            }
        }
        Ok(if self.last >= 50 && self.processed_reported > 0 {
            Handled::Stop
        } else {
            Handled::Idle
        })
    }

    fn on_tick(&mut self, Guard: Guard) -> Result<Handled, StageError> {
        Ok(Handled::Stop) // the 3 s guard
    }
}

#[test]
fn data_wakes_the_subscriber_and_heartbeats_flow() -> Result<(), Box<dyn std::error::Error>> {
    let domain_config = svm_stage::iceoryx_config(&config("x").domain, None)?;
    {
        let mut consumer_stage = Stage::start(config("consumer"))?;
        let names = consumer_stage.names().clone();
        let mut consumer = Consumer {
            states: consumer_stage.input::<RobotState>(&names.robot_state())?,
            health: consumer_stage.input::<StageHealth>(&names.health("producer"))?,
            last: 0,
            beats: 0,
            processed_reported: 0,
        };
        let wakes = Wakes::new()
            .on(&consumer.states, ConsumerInput::States)
            .on(&consumer.health, ConsumerInput::Health)
            .every(Duration::from_secs(3), Guard);

        let producer = std::thread::spawn(move || -> Result<u64, String> {
            let mut stage = Stage::start(config("producer")).map_err(|e| e.to_string())?;
            let out = stage
                .output::<RobotState>(&stage.names().robot_state())
                .map_err(|e| e.to_string())?;
            let mut node = Producer { out, sent: 0 };
            let wakes = Wakes::new().every(Duration::from_millis(5), Publish);
            let reason = stage
                .run_node(&mut node, &wakes)
                .map_err(|e| e.to_string())?;
            assert_eq!(reason, StopReason::Requested);
            Ok(node.sent)
        });

        let reason = consumer_stage.run_node(&mut consumer, &wakes)?;
        assert_eq!(reason, StopReason::Requested);
        assert!(consumer.last >= 50, "received up to {}", consumer.last);
        assert!(consumer.beats > 0);
        assert!(
            consumer.processed_reported > 0,
            "the runtime counts the producer's processed ticks in its heartbeat"
        );
        let produced = producer.join().map_err(|_| "producer panicked")??;
        assert_eq!(produced, 60);
    }
    // SAFETY: the domain is private to this test and all its nodes are dropped.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&domain_config) }?;
    Ok(())
}

/// Fails on its third tick.
struct Failing {
    ticks: u32,
}

#[derive(Debug)]
enum TestError {
    Stage,
    Tick(u32),
}

impl From<StageError> for TestError {
    fn from(_: StageError) -> Self {
        TestError::Stage
    }
}

#[derive(Clone, Copy, Debug)]
struct Tick;

impl Node for Failing {
    type Input = Never;
    type Tick = Tick;
    type Error = TestError;

    fn on_tick(&mut self, Tick: Tick) -> Result<Handled, TestError> {
        self.ticks += 1;
        if self.ticks == 3 {
            Err(TestError::Tick(self.ticks))
        } else {
            Ok(Handled::Idle)
        }
    }
}

#[test]
fn a_failing_handler_stops_the_loop_with_its_error() -> Result<(), Box<dyn std::error::Error>> {
    let mut c = config("fallible");
    c.domain = format!("svmt{}rf_", std::process::id());
    let domain_config = svm_stage::iceoryx_config(&c.domain, None)?;
    {
        let mut stage = Stage::start(c)?;
        let mut node = Failing { ticks: 0 };
        let wakes = Wakes::new().every(Duration::from_millis(2), Tick);
        let outcome = stage.run_node(&mut node, &wakes);
        assert!(matches!(outcome, Err(TestError::Tick(3))), "{outcome:?}");
        assert_eq!(node.ticks, 3, "no call after the error");
    }
    // SAFETY: the domain is private to this test and its node is dropped.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&domain_config) }?;
    Ok(())
}
