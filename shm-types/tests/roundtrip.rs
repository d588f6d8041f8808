//! A message through a real iceoryx2 publish-subscribe service, written in place.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use iceoryx2::prelude::*;
use shm_types::{zeroed_in_place, RgbdFrame, RobotState, ServiceNames, MAX_PIXELS};

fn unique_prefix(test: &str) -> ServiceNames {
    ServiceNames::new(&format!("svmtest-{}-{test}", std::process::id()))
}

/// A private iceoryx2 domain (file prefix) per test, removed when dropped, so that the test
/// leaves nothing in /dev/shm.
struct Domain {
    config: Config,
}

impl Domain {
    fn new(test: &str) -> Result<Self, Box<dyn std::error::Error>> {
        let mut config = Config::default();
        config.global.prefix = format!("svmt{}{test}_", std::process::id())
            .as_str()
            .try_into()?;
        Ok(Self { config })
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        // SAFETY: the domain's prefix is unique to this test, so no other process uses it, and
        // every node of the test was dropped before the domain.
        let _ =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.config) };
    }
}

#[test]
fn rgbd_frame_round_trips_through_shared_memory() -> Result<(), Box<dyn std::error::Error>> {
    let names = unique_prefix("rgbd");
    let domain = Domain::new("rgbd")?;
    let node = NodeBuilder::new()
        .config(&domain.config)
        .create::<ipc::Service>()?;
    let service = node
        .service_builder(&names.camera_rgbd().as_str().try_into()?)
        .publish_subscribe::<RgbdFrame>()
        .open_or_create()?;
    let publisher = service.publisher_builder().create()?;
    let subscriber = service.subscriber_builder().create()?;

    let mut sample = publisher.loan_uninit()?;
    let frame = zeroed_in_place(sample.payload_mut());
    frame.header.sequence = 42;
    frame.header.width = 640;
    frame.header.height = 480;
    frame.header.depth_scale_m = 1e-4;
    for (i, px) in frame.rgb.iter_mut().enumerate() {
        *px = (i % 251) as u8;
    }
    frame.depth[MAX_PIXELS - 1] = 12345;
    // SAFETY: every byte of the payload was written by `zeroed_in_place` and then above.
    let sample = unsafe { sample.assume_init() };
    sample.send()?;

    let Some(received) = subscriber.receive()? else {
        return Err("no sample".into());
    };
    assert_eq!(received.header.sequence, 42);
    assert_eq!(received.header.pixels(), MAX_PIXELS);
    assert!(received
        .rgb
        .iter()
        .enumerate()
        .all(|(i, &px)| px == (i % 251) as u8));
    assert_eq!(received.depth[MAX_PIXELS - 1], 12345);
    Ok(())
}

#[test]
fn a_different_layout_is_refused() -> Result<(), Box<dyn std::error::Error>> {
    let names = unique_prefix("layout");
    let domain = Domain::new("layout")?;
    let node = NodeBuilder::new()
        .config(&domain.config)
        .create::<ipc::Service>()?;
    let _service = node
        .service_builder(&names.robot_state().as_str().try_into()?)
        .publish_subscribe::<RobotState>()
        .open_or_create()?;
    // A process built against another message type (here: a bare u64) cannot open it.
    let other = node
        .service_builder(&names.robot_state().as_str().try_into()?)
        .publish_subscribe::<u64>()
        .open();
    assert!(
        other.is_err(),
        "a service of another type name must be refused"
    );
    Ok(())
}
