//! The camera stage's backends as nodes: `sim` renders a frame on every frame period from
//! the newest truth of `sim/world`; `replay` plays a recording at its recorded rate.

use std::time::Duration;

use shm_types::{monotonic_ns, RgbdFrame, SimWorld};
use svm_recording::Replay;
use svm_stage::{Handled, Input, Never, Output, Stage, StageError, Wakes};

use crate::{CaptureError, SimCamera};

/// Why the camera stage stopped.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum CameraError {
    /// The stage runtime failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// A frame could not be rendered.
    #[error(transparent)]
    Capture(#[from] CaptureError),
}

/// What wakes the sim camera besides its frame period.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimCameraInput {
    /// `sim/world`: the robot's truth at 100 Hz.
    Truth,
}

/// The camera's frame period.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FramePeriod;

/// The sim camera on its ports.
pub struct SimCameraStage {
    camera: SimCamera,
    latest: Option<SimWorld>,
    truth: Input<SimWorld>,
    frames: Output<RgbdFrame>,
}

impl SimCameraStage {
    /// Opens the camera's ports on `stage`. Frame sequence numbers identify frames downstream
    /// (the lifter pairs a target with its frame by number), so a restarted or swapped-in
    /// camera must never reuse one: numbering starts at the monotonic clock in milliseconds,
    /// which runs ahead of any camera's count.
    pub fn open(
        stage: &Stage,
        mut camera: SimCamera,
        period: Duration,
    ) -> Result<(Self, Wakes<SimCameraInput, FramePeriod>), StageError> {
        camera.continue_after(monotonic_ns() / 1_000_000);
        tracing::info!(
            fps = 1.0 / period.as_secs_f64(),
            pid = std::process::id(),
            first = camera.sequence() + 1,
            "camera sim running"
        );
        let names = stage.names();
        let this = Self {
            camera,
            latest: None,
            truth: stage.input(&names.sim_world())?,
            frames: stage.output(&names.camera_rgbd())?,
        };
        let wakes = Wakes::new()
            .on(&this.truth, SimCameraInput::Truth)
            .every(period, FramePeriod);
        Ok((this, wakes))
    }
}

impl svm_stage::Node for SimCameraStage {
    type Input = SimCameraInput;
    type Tick = FramePeriod;
    type Error = CameraError;

    fn on_input(&mut self, SimCameraInput::Truth: SimCameraInput) -> Result<Handled, CameraError> {
        if let Some(w) = self.truth.latest()? {
            self.latest = Some(*w);
        }
        Ok(Handled::Idle)
    }

    fn on_tick(&mut self, FramePeriod: FramePeriod) -> Result<Handled, CameraError> {
        // Render from the freshest truth (the robot publishes it at 100 Hz).
        if let Some(w) = self.truth.latest()? {
            self.latest = Some(*w);
        }
        let Some(world) = self.latest else {
            return Ok(Handled::Idle);
        };
        let mut render = Ok(());
        let camera = &mut self.camera;
        self.frames
            .publish(|f| render = camera.capture(&world, f))?;
        render?;
        Ok(Handled::one(self.camera.sequence()))
    }
}

/// A recording played at its mean recorded frame rate, with fresh capture stamps.
pub struct ReplayStage {
    replay: Replay,
    repeat: bool,
    index: usize,
    sequence: u64,
    frames: Output<RgbdFrame>,
}

impl ReplayStage {
    /// The period the recording was captured at (its mean frame interval; 15 fps for a
    /// recording of one frame).
    pub fn period(replay: &Replay) -> Duration {
        let frames = replay.recording.frames.len();
        let total: u64 = (1..frames).map(|i| replay.interval_ns(i)).sum();
        let mean_ns = if frames > 1 {
            total / (frames as u64 - 1)
        } else {
            66_666_667
        };
        Duration::from_nanos(mean_ns.max(1_000_000))
    }

    /// Opens the replay's output on `stage`; `repeat` starts again after the last frame.
    pub fn open(
        stage: &Stage,
        replay: Replay,
        repeat: bool,
    ) -> Result<(Self, Wakes<Never, FramePeriod>), StageError> {
        let period = Self::period(&replay);
        let this = Self {
            replay,
            repeat,
            index: 0,
            // As for the sim camera: never reuse a predecessor's sequence numbers.
            sequence: monotonic_ns() / 1_000_000,
            frames: stage.output(&stage.names().camera_rgbd())?,
        };
        Ok((this, Wakes::new().every(period, FramePeriod)))
    }
}

impl svm_stage::Node for ReplayStage {
    type Input = Never;
    type Tick = FramePeriod;
    type Error = StageError;

    fn on_tick(&mut self, FramePeriod: FramePeriod) -> Result<Handled, StageError> {
        if self.index >= self.replay.recording.frames.len() {
            if !self.repeat {
                return Ok(Handled::Idle);
            }
            self.index = 0;
        }
        self.sequence += 1;
        let (index, sequence, now) = (self.index, self.sequence, monotonic_ns());
        let replay = &self.replay;
        self.frames
            .publish(|f| replay.write(index, sequence, now, f))?;
        self.index += 1;
        Ok(Handled::one(sequence))
    }
}
