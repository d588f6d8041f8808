//! The bridge stage: two hosts' pipelines joined over Zenoh.
//!
//! Inside a host every stage talks over iceoryx2 shared memory; between hosts a bridge
//! process on each side carries the topics a remote stage needs (`docs/remote.md`): the robot
//! sends the inpainted frames, the goal, the robot's states and the lifter's points, and the
//! GPU workstation sends back the 2D targets and its stages' heartbeats. Each side publishes
//! what it receives into its own iceoryx2 domain, where the stages run unchanged.
//!
//! - [`wire`]: the payloads (JPEG colour, zstd depth and mask, small messages as bytes),
//!   refused by name when a peer's layout differs.
//! - [`topics`]: what may cross, and what never does (robot commands, simulator truth).
//! - [`link`]: the Zenoh session (explicit TCP endpoints, no scouting) and the round trips.
//! - [`node`]: the stage: the newest sample only on the wire (`CongestionControl::Drop`,
//!   one slot per received topic), so that a slow link costs freshness, not a backlog.

pub mod link;
pub mod node;
pub mod topics;
pub mod wire;
