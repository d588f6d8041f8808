//! The messages every SVM process exchanges, and their service names: the only contract
//! between processes (shared/DESIGN.md §3).
//!
//! Every message is `#[repr(C)]`, `bytemuck::Pod` (no pointers, no padding surprises), iceoryx2
//! `ZeroCopySend` with an explicit versioned type name, and has its size pinned by a
//! compile-time assert, so that a process built against another layout is refused by iceoryx2
//! instead of misreading bytes. Large frames are meant to be written in place into a loaned
//! sample; see [`zeroed_in_place`].

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Largest frame the messages carry.
pub const MAX_WIDTH: usize = 640;
pub const MAX_HEIGHT: usize = 480;
pub const MAX_PIXELS: usize = MAX_WIDTH * MAX_HEIGHT;
/// Source frames an inpainted frame can be filled from.
pub const MAX_INPAINT_SOURCES: usize = 10;

/// `CLOCK_MONOTONIC` in nanoseconds, shared by every process on the host (0 if the clock
/// cannot be read, which Linux never does for this clock).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `clock_gettime` writes one `timespec` into the valid, exclusively borrowed
    // pointer we pass.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Pinhole intrinsics of a frame (pixels), pixel centres at integer coordinates.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::Intrinsics")]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Stamps carried forward by every message derived from a frame (ns, `CLOCK_MONOTONIC`; 0 =
/// not reached). End-to-end latency is read from these, never guessed.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::LatencyTrace")]
pub struct LatencyTrace {
    pub capture_ns: u64,
    pub inpainted_ns: u64,
    pub localized_ns: u64,
    pub lifted_ns: u64,
    pub commanded_ns: u64,
}

/// Header of an RGB-D frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::FrameHeader")]
pub struct FrameHeader {
    pub sequence: u64,
    pub capture_ns: u64,
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    pub trace: LatencyTrace,
}

impl FrameHeader {
    /// Pixels in use (`width × height`), never more than [`MAX_PIXELS`].
    pub fn pixels(&self) -> usize {
        (self.width as usize * self.height as usize).min(MAX_PIXELS)
    }
}

/// An RGB-D frame of the wrist camera: RGB8 interleaved and aligned depth (0 = no depth), both
/// row-major with a stride of `header.width`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::RgbdFrame")]
pub struct RgbdFrame {
    pub header: FrameHeader,
    pub rgb: [u8; MAX_PIXELS * 3],
    pub depth: [u16; MAX_PIXELS],
}

/// A frame after the inpainter: the gripper painted out (or passed through).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::InpaintedFrame")]
pub struct InpaintedFrame {
    pub header: FrameHeader,
    pub rgb: [u8; MAX_PIXELS * 3],
    pub depth: [u16; MAX_PIXELS],
    /// The gripper mask used (255 = masked).
    pub mask: [u8; MAX_PIXELS],
    /// Sequence numbers of the frames that filled the mask, most recent first.
    pub source_sequences: [u64; MAX_INPAINT_SOURCES],
    pub source_count: u32,
    /// Masked pixels filled from earlier frames, and by the fallback fill.
    pub filled_from_sources: u32,
    pub filled_by_fallback: u32,
    /// 0 = passthrough, 1 = inpainted.
    pub inpainted: u32,
}

/// Where a 2D target came from.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelSource {
    Detector = 1,
    Tracker = 2,
}

/// Validity of a target.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TargetStatus {
    Valid = 1,
    Lost = 2,
    Occluded = 3,
    Invalid = 4,
}

impl TargetStatus {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Valid),
            2 => Some(Self::Lost),
            3 => Some(Self::Occluded),
            4 => Some(Self::Invalid),
            _ => None,
        }
    }
}

/// A 2D target in a frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::PixelTarget")]
pub struct PixelTarget {
    pub frame_sequence: u64,
    pub capture_ns: u64,
    pub goal_id: u64,
    pub u: f64,
    pub v: f64,
    pub score: f32,
    /// [`PixelSource`] as u32.
    pub source: u32,
    /// Box (x0, y0, x1, y1) in pixels; zero when the source has none.
    pub bbox: [f32; 4],
    /// [`TargetStatus`] as u32.
    pub status: u32,
    pub inliers: u32,
    pub trace: LatencyTrace,
}

/// Where a 3D target's depth came from.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthSource {
    Current = 1,
    PriorFrame = 2,
    Inpainted = 3,
}

/// A 3D target.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::PointTarget")]
pub struct PointTarget {
    pub frame_sequence: u64,
    pub capture_ns: u64,
    pub goal_id: u64,
    pub point_camera: [f64; 3],
    pub point_odom: [f64; 3],
    /// [`DepthSource`] as u32.
    pub depth_source: u32,
    /// [`TargetStatus`] as u32.
    pub status: u32,
    /// Why the target is not valid (0 = none); see the lifter's reason codes.
    pub reason: u32,
    pub _pad: u32,
    pub trace: LatencyTrace,
}

/// Joint order of [`RobotState::position`]: base x, y, θ (odometry), lift, arm, wrist yaw,
/// pitch, roll, gripper.
pub const ROBOT_JOINTS: usize = 9;
/// Commanded joints of [`RobotCommand::velocity`]: base forward, base rotation, lift, arm, wrist
/// yaw, pitch, roll, gripper.
pub const COMMAND_JOINTS: usize = 8;

/// The robot's reported state (encoders and odometry), never simulator truth.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::RobotState")]
pub struct RobotState {
    pub stamp_ns: u64,
    pub sequence: u64,
    pub position: [f64; ROBOT_JOINTS],
    /// Base forward and rotation rates, then the other joints' velocities.
    pub velocity: [f64; ROBOT_JOINTS],
    /// Bit 0: stopped by the command deadline; bit 1: in contact.
    pub flags: u32,
    pub _pad: u32,
}

pub const ROBOT_FLAG_DEADLINE_STOP: u32 = 1;
pub const ROBOT_FLAG_CONTACT: u32 = 2;

/// A joint velocity command, valid until `valid_until_ns`, after which the robot stops by
/// itself.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::RobotCommand")]
pub struct RobotCommand {
    pub stamp_ns: u64,
    pub valid_until_ns: u64,
    pub velocity: [f64; COMMAND_JOINTS],
    pub goal_id: u64,
    pub trace: LatencyTrace,
}

/// Fixed-capacity UTF-8 text types (NUL-padded): `Text64` for names and reasons, `Text256`
/// for the supervisor's reports.
macro_rules! text_type {
    ($name:ident, $n:literal, $type_name:literal) => {
        /// Fixed-capacity UTF-8 text in a message (NUL-padded).
        #[repr(C)]
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable, ZeroCopySend)]
        #[type_name($type_name)]
        pub struct $name {
            pub bytes: [u8; $n],
        }

        impl Default for $name {
            fn default() -> Self {
                Self { bytes: [0; $n] }
            }
        }

        impl $name {
            /// `text`, truncated at a character boundary to fit.
            pub fn new(text: &str) -> Self {
                let mut bytes = [0u8; $n];
                let mut end = text.len().min($n);
                while !text.is_char_boundary(end) {
                    end -= 1;
                }
                bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
                Self { bytes }
            }

            pub fn as_str(&self) -> &str {
                let end = self.bytes.iter().position(|&b| b == 0).unwrap_or($n);
                match std::str::from_utf8(&self.bytes[..end]) {
                    Ok(s) => s,
                    Err(e) => {
                        std::str::from_utf8(&self.bytes[..e.valid_up_to()]).unwrap_or_default()
                    }
                }
            }
        }
    };
}

text_type!(Text64, 64, "svm::v1::Text64");
text_type!(Text256, 256, "svm::v1::Text256");

/// What to reach and how.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::TaskGoal")]
pub struct TaskGoal {
    /// Increases with every new goal; 0 = no goal (cancel).
    pub goal_id: u64,
    pub stamp_ns: u64,
    /// Semantic label ("knob"), or empty for a clicked target.
    pub label: Text64,
    /// Clicked pixel and the frame it was clicked on.
    pub click_u: f64,
    pub click_v: f64,
    pub click_frame_sequence: u64,
    /// 1 = grasp, 2 = push.
    pub interaction: u32,
    /// [`GOAL_FLAG_OPEN_LOOP`], [`GOAL_FLAG_NO_INPAINT`].
    pub flags: u32,
}

pub const INTERACTION_GRASP: u32 = 1;
pub const INTERACTION_PUSH: u32 = 2;
pub const GOAL_FLAG_OPEN_LOOP: u32 = 1;
pub const GOAL_FLAG_NO_INPAINT: u32 = 2;

/// Phases of the task state machine.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskPhase {
    Idle = 0,
    LookAround = 1,
    Servo = 2,
    Primitive = 3,
    Done = 4,
    Failed = 5,
}

/// Where the task is.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::TaskStatus")]
pub struct TaskStatus {
    pub goal_id: u64,
    pub stamp_ns: u64,
    /// [`TaskPhase`] as u32.
    pub phase: u32,
    pub _pad: u32,
    pub remaining_error_m: f64,
    pub reason: Text64,
}

/// A stage's heartbeat.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v2::StageHealth")]
pub struct StageHealth {
    pub stamp_ns: u64,
    pub stage: Text64,
    pub backend: Text64,
    pub pid: u32,
    /// [`STAGE_STATE_RUNNING`], [`STAGE_STATE_STANDBY`], …
    pub state: u32,
    pub last_sequence: u64,
    pub processed: u64,
    pub dropped: u64,
    pub processing_p50_us: f32,
    pub processing_p99_us: f32,
    /// Input and tick events the stage has handled (a standby instance warms up on them).
    pub wakes: u64,
}

/// [`StageHealth::state`]: starting.
pub const STAGE_STATE_STARTING: u32 = 1;
/// Running and publishing.
pub const STAGE_STATE_RUNNING: u32 = 2;
/// Loading or warming up before its first output.
pub const STAGE_STATE_WARMING_UP: u32 = 3;
/// Stopping on a signal.
pub const STAGE_STATE_STOPPING: u32 = 4;
/// Processing its inputs but publishing nothing: a hot swap's new instance before hand-over,
/// or the old one after it.
pub const STAGE_STATE_STANDBY: u32 = 5;

/// The name of a [`StageHealth::state`].
pub fn stage_state_name(state: u32) -> &'static str {
    match state {
        STAGE_STATE_STARTING => "starting",
        STAGE_STATE_RUNNING => "running",
        STAGE_STATE_WARMING_UP => "warming-up",
        STAGE_STATE_STOPPING => "stopping",
        STAGE_STATE_STANDBY => "standby",
        _ => "unknown",
    }
}

/// The supervisor to one stage instance (addressed by pid): start or stop publishing.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::StageControl")]
pub struct StageControl {
    pub stamp_ns: u64,
    /// The instance this is for; every other instance of the stage ignores it.
    pub pid: u32,
    /// [`STAGE_CONTROL_ACTIVATE`] or [`STAGE_CONTROL_STANDBY`].
    pub command: u32,
}

pub const STAGE_CONTROL_ACTIVATE: u32 = 1;
pub const STAGE_CONTROL_STANDBY: u32 = 2;

/// Room for `key=value` settings in one [`ControlRequest`].
pub const MAX_CONTROL_SETTINGS: usize = 8;
/// Room for stages in one [`ControlResponse`].
pub const MAX_SUPERVISED_STAGES: usize = 8;

/// A request to the running supervisor (`svm status`, `svm swap`, `svm down`), over iceoryx2
/// request-response.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::ControlRequest")]
pub struct ControlRequest {
    /// [`CONTROL_STATUS`], [`CONTROL_SWAP`] or [`CONTROL_STOP`].
    pub kind: u32,
    pub setting_count: u32,
    pub stage: Text64,
    pub backend: Text64,
    /// `key=value`: the stage flag `--key value` (replaced or added).
    pub settings: [Text64; MAX_CONTROL_SETTINGS],
}

pub const CONTROL_STATUS: u32 = 1;
pub const CONTROL_SWAP: u32 = 2;
pub const CONTROL_STOP: u32 = 3;

/// What the supervisor knows of one stage.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::SupervisedStage")]
pub struct SupervisedStage {
    pub name: Text64,
    pub backend: Text64,
    /// The publishing instance (0 while none runs).
    pub pid: u32,
    /// [`SUPERVISED_RUNNING`], [`SUPERVISED_RESTARTING`], [`SUPERVISED_FAILED`],
    /// [`SUPERVISED_STOPPED`].
    pub state: u32,
    /// Restarts since the pipeline came up.
    pub restarts: u32,
    /// Restarts inside the current window (the policy's limit applies to these).
    pub restarts_in_window: u32,
    /// The stage's newest supervision event.
    pub last_event: Text256,
}

pub const SUPERVISED_RUNNING: u32 = 1;
pub const SUPERVISED_RESTARTING: u32 = 2;
pub const SUPERVISED_FAILED: u32 = 3;
pub const SUPERVISED_STOPPED: u32 = 4;
pub const SUPERVISED_STARTING: u32 = 5;

/// The names of [`SupervisedStage::state`], index = value − 1.
pub const SUPERVISED_STATE_NAMES: [&str; 5] =
    ["running", "restarting", "failed", "stopped", "starting"];

/// The name of a [`SupervisedStage::state`].
pub fn supervised_state_name(state: u32) -> &'static str {
    (state as usize)
        .checked_sub(1)
        .and_then(|i| SUPERVISED_STATE_NAMES.get(i))
        .copied()
        .unwrap_or("unknown")
}

/// The supervisor's answer.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::ControlResponse")]
pub struct ControlResponse {
    /// 1: done; 0: refused or failed, `message` says why.
    pub ok: u32,
    pub stage_count: u32,
    pub supervisor_pid: u32,
    pub _pad: u32,
    pub message: Text256,
    pub stages: [SupervisedStage; MAX_SUPERVISED_STAGES],
}

/// Simulator truth for the sim camera (never for pipeline stages): the episode's scene and the
/// robot's true joint state.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::SimWorld")]
pub struct SimWorld {
    pub stamp_ns: u64,
    pub episode: u64,
    pub scene_seed: u64,
    /// Index into the task families (knob-cabinet = 0 … toggle-switch = 5).
    pub family: u32,
    /// Tool-surface contacts so far in the episode.
    pub contacts: u32,
    pub true_position: [f64; ROBOT_JOINTS],
    /// The last contact: point on the tool (odom, true), object and solid of the scene.
    pub last_contact_point: [f64; 3],
    pub last_contact_object: u64,
    pub last_contact_solid: u32,
    pub _pad: u32,
}

/// Sim only: start a new episode in the running simulator (`svm eval` between episodes). The
/// robot process rebuilds its world (scene and imperfections) for `family` and `scene_seed`,
/// numbers it `episode` and publishes the new truth; the sim camera follows that truth. Stages
/// see a new start pose; their per-task state resets with the next goal.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, ZeroCopySend)]
#[type_name("svm::v1::SimReset")]
pub struct SimReset {
    pub stamp_ns: u64,
    /// The new episode's number, as [`SimWorld::episode`] will carry it; must differ from the
    /// current one.
    pub episode: u64,
    pub scene_seed: u64,
    /// Index into the task families, as in [`SimWorld::family`].
    pub family: u32,
    pub _pad: u32,
}

// Layouts are part of the protocol: any change must bump the type names' version.
const _: () = assert!(size_of::<Intrinsics>() == 32);
const _: () = assert!(size_of::<LatencyTrace>() == 40);
const _: () = assert!(size_of::<FrameHeader>() == 104);
const _: () = assert!(size_of::<RgbdFrame>() == 104 + MAX_PIXELS * 5);
const _: () = assert!(align_of::<RgbdFrame>() == 8);
const _: () =
    assert!(size_of::<InpaintedFrame>() == 104 + MAX_PIXELS * 6 + 8 * MAX_INPAINT_SOURCES + 16);
const _: () = assert!(size_of::<PixelTarget>() == 112);
const _: () = assert!(size_of::<PointTarget>() == 128);
const _: () = assert!(size_of::<RobotState>() == 168);
const _: () = assert!(size_of::<RobotCommand>() == 128);
const _: () = assert!(size_of::<TaskGoal>() == 112);
const _: () = assert!(size_of::<TaskStatus>() == 96);
const _: () = assert!(size_of::<StageHealth>() == 184);
const _: () = assert!(size_of::<StageControl>() == 16);
const _: () = assert!(size_of::<ControlRequest>() == 648);
const _: () = assert!(size_of::<SupervisedStage>() == 400);
const _: () = assert!(size_of::<ControlResponse>() == 16 + 256 + 8 * 400);
const _: () = assert!(size_of::<SimWorld>() == 144);
const _: () = assert!(size_of::<SimReset>() == 32);

/// Service names, all under one configurable prefix (default `svm`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    pub const DEFAULT_PREFIX: &'static str = "svm";

    pub fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.trim_end_matches('/').to_string(),
        }
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn name(&self, topic: &str) -> String {
        format!("{}/{topic}", self.prefix)
    }

    pub fn camera_rgbd(&self) -> String {
        self.name("camera/rgbd")
    }
    pub fn inpainter_frame(&self) -> String {
        self.name("inpainter/frame")
    }
    pub fn perception_pixel(&self) -> String {
        self.name("perception/pixel")
    }
    pub fn lifter_point(&self) -> String {
        self.name("lifter/point")
    }
    pub fn robot_state(&self) -> String {
        self.name("robot/state")
    }
    pub fn robot_command(&self) -> String {
        self.name("robot/command")
    }
    pub fn task_goal(&self) -> String {
        self.name("task/goal")
    }
    pub fn task_status(&self) -> String {
        self.name("task/status")
    }
    pub fn sim_world(&self) -> String {
        self.name("sim/world")
    }
    pub fn sim_reset(&self) -> String {
        self.name("sim/reset")
    }
    /// Heartbeats of one stage.
    pub fn health(&self, stage: &str) -> String {
        self.name(&format!("{stage}/health"))
    }
    /// The supervisor's commands to the instances of one stage.
    pub fn stage_control(&self, stage: &str) -> String {
        self.name(&format!("{stage}/control"))
    }
    /// The running supervisor's request-response service (`svm status/swap/down`).
    pub fn supervisor_control(&self) -> String {
        self.name("supervisor/control")
    }
    /// The event service that wakes the subscribers of `topic_service`.
    pub fn event_for(topic_service: &str) -> String {
        format!("{topic_service}/event")
    }
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self::new(Self::DEFAULT_PREFIX)
    }
}

/// Writes zeros into a loaned, uninitialised payload in place and returns it initialised, so
/// that a multi-megabyte frame is never built on the stack.
pub fn zeroed_in_place<T: Pod>(slot: &mut std::mem::MaybeUninit<T>) -> &mut T {
    // SAFETY: `slot` points to `size_of::<T>()` writable bytes; all-zero bytes are a valid `T`
    // because `T: Pod` (which implies `Zeroable`).
    unsafe {
        std::ptr::write_bytes(slot.as_mut_ptr(), 0, 1);
        slot.assume_init_mut()
    }
}

impl std::fmt::Debug for RgbdFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RgbdFrame")
            .field("header", &self.header)
            .finish_non_exhaustive()
    }
}

impl std::fmt::Debug for InpaintedFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InpaintedFrame")
            .field("header", &self.header)
            .field("source_count", &self.source_count)
            .field("inpainted", &self.inpainted)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_round_trips_and_truncates() {
        assert_eq!(Text64::new("knob").as_str(), "knob");
        let long = "é".repeat(40); // 80 bytes
        let t = Text64::new(&long);
        assert_eq!(t.as_str().len(), 64);
        assert!(t.as_str().chars().all(|c| c == 'é'));
    }

    #[test]
    fn service_names_share_a_prefix() {
        let n = ServiceNames::new("test42/");
        assert_eq!(n.camera_rgbd(), "test42/camera/rgbd");
        assert_eq!(n.health("servo"), "test42/servo/health");
        assert_eq!(
            ServiceNames::event_for(&n.robot_state()),
            "test42/robot/state/event"
        );
    }

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0 && b >= a);
    }
}
