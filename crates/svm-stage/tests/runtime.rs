//! Two stages on threads, in a private iceoryx2 domain: data wakes the subscriber, ticks
//! drive the publisher, heartbeats are published, and nothing is left in /dev/shm.

use std::time::Duration;

use iceoryx2::prelude::*;
use shm_types::{RobotState, StageHealth};
use svm_stage::{Flow, Stage, StageConfig, StopReason, Wake};

fn config(stage: &str) -> StageConfig {
    let mut c = StageConfig::new(stage, "test");
    c.prefix = format!("svmtest{}", std::process::id());
    c.domain = format!("svmt{}rt_", std::process::id());
    c.heartbeat_period = Duration::from_millis(20);
    c
}

#[test]
fn data_wakes_the_subscriber_and_heartbeats_flow() -> Result<(), Box<dyn std::error::Error>> {
    let domain_config = svm_stage::iceoryx_config(&config("x").domain, None)?;
    {
        let mut consumer = Stage::start(config("consumer"))?;
        let names = consumer.names().clone();
        let states = consumer.input::<RobotState>(&names.robot_state())?;
        let health = consumer.input::<StageHealth>(&names.health("producer"))?;

        let producer = std::thread::spawn(move || -> Result<u64, String> {
            let mut stage = Stage::start(config("producer")).map_err(|e| e.to_string())?;
            let mut out = stage
                .output::<RobotState>(&stage.names().robot_state())
                .map_err(|e| e.to_string())?;
            let mut n = 0u64;
            stage
                .run(&[], &[Duration::from_millis(5)], |wake, stats| {
                    assert_eq!(wake, Wake::Tick(0));
                    n += 1;
                    let _ = out.publish(|s| s.sequence = n);
                    stats.record(n, Duration::from_micros(10));
                    if n == 60 {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    }
                })
                .map_err(|e| e.to_string())?;
            Ok(n)
        });

        let mut last = 0;
        let mut beats = 0;
        let listeners = [states.listener(), health.listener()];
        let reason = consumer.run(
            &listeners,
            &[Duration::from_secs(3)],
            |wake, _| match wake {
                Wake::Input(0) => {
                    if let Ok(Some(s)) = states.latest() {
                        assert!(s.sequence > last, "in order");
                        last = s.sequence;
                    }
                    if last >= 50 && beats > 0 {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    }
                }
                Wake::Input(_) => {
                    let _ = health.drain(|h| {
                        assert_eq!(h.stage.as_str(), "producer");
                        assert_eq!(h.pid, std::process::id());
                        beats += 1;
                    });
                    Flow::Continue
                }
                Wake::Tick(_) => Flow::Stop, // the 3 s guard
            },
        )?;
        assert_eq!(reason, StopReason::Requested);
        assert!(last >= 50, "received up to {last}");
        assert!(beats > 0);
        let produced = producer.join().map_err(|_| "producer panicked")??;
        assert_eq!(produced, 60);
    }
    // SAFETY: the domain is private to this test and all its nodes are dropped.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&domain_config) }?;
    Ok(())
}

#[test]
fn a_failing_handler_stops_the_loop_with_its_error() -> Result<(), Box<dyn std::error::Error>> {
    let mut c = config("fallible");
    c.domain = format!("svmt{}rf_", std::process::id());
    let domain_config = svm_stage::iceoryx_config(&c.domain, None)?;
    {
        let mut stage = Stage::start(c)?;
        let mut ticks = 0;
        let outcome = stage.run_fallible(&[], &[Duration::from_millis(2)], |_, _| {
            ticks += 1;
            if ticks == 3 {
                Err(format!("tick {ticks} failed"))
            } else {
                Ok(())
            }
        })?;
        assert_eq!(outcome, Err("tick 3 failed".to_string()));
        assert_eq!(ticks, 3, "no call after the error");
    }
    // SAFETY: the domain is private to this test and its node is dropped.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&domain_config) }?;
    Ok(())
}
