//! Faults injected into a running episode (`svm run --fault`, the fault-injection tests,
//! `svm bench swap`) and what the pipeline did about them, measured from the messages: gaps
//! in `perception/pixel` and `robot/command`, the servo's missed control periods, and every
//! moving command whose target was older than the servo's limit.

use std::collections::HashSet;
use std::time::Instant;

use serde::Serialize;
use shm_types::{monotonic_ns, PixelTarget, RobotCommand, TaskPhase};
use svm_supervisor::Pipeline;

use crate::observer::ServoLimits;

/// What is done to a stage.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultAction {
    /// SIGKILL the stage's publishing instance (a crash).
    Kill,
    /// SIGSTOP it: alive but silent (a hang); the supervisor must notice and SIGKILL it.
    Hang,
    /// Hot-swap it to this backend with these `key=value` settings.
    Swap {
        /// The new backend.
        backend: String,
        /// `key=value` settings of the new instance.
        settings: Vec<(String, String)>,
    },
    /// Nothing: a reference window measured like the others (`mark:servo@S`).
    Mark,
}

/// A fault `after_servo_s` seconds into the servo phase.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fault {
    /// The stage it hits.
    pub stage: String,
    /// What is done to it.
    pub action: FaultAction,
    /// When: seconds after the servo phase began.
    pub after_servo_s: f64,
}

impl std::str::FromStr for Fault {
    type Err = String;

    /// `kill:STAGE@S`, `hang:STAGE@S` or `swap:STAGE=BACKEND[,key=value…]@S`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let usage = || {
            format!(
                "fault `{text}`: expected kill:STAGE@SECONDS, hang:STAGE@SECONDS, swap:STAGE=BACKEND[,key=value…]@SECONDS or mark:STAGE@SECONDS"
            )
        };
        let (spec, at) = text.rsplit_once('@').ok_or_else(usage)?;
        let after_servo_s: f64 = at.trim().parse().map_err(|_| usage())?;
        if !(after_servo_s.is_finite() && after_servo_s >= 0.0) {
            return Err(usage());
        }
        let (kind, rest) = spec.split_once(':').ok_or_else(usage)?;
        let (stage, action) = match kind {
            "kill" => (rest.to_string(), FaultAction::Kill),
            "hang" => (rest.to_string(), FaultAction::Hang),
            "mark" => (rest.to_string(), FaultAction::Mark),
            "swap" => {
                let choice: svm_supervisor::BackendChoice =
                    rest.parse().map_err(|e| format!("fault `{text}`: {e}"))?;
                (
                    choice.stage,
                    FaultAction::Swap {
                        backend: choice.backend,
                        settings: choice.settings,
                    },
                )
            }
            _ => return Err(usage()),
        };
        if !svm_supervisor::STAGES.contains(&stage.as_str()) {
            return Err(format!(
                "fault `{text}`: unknown stage `{stage}`; stages: {}",
                svm_supervisor::STAGES.join(", ")
            ));
        }
        Ok(Fault {
            stage,
            action,
            after_servo_s,
        })
    }
}

/// One injected fault and what followed it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FaultRecord {
    /// The fault as `--fault` takes it.
    pub fault: String,
    /// Monotonic stamp of the injection (ns).
    pub at_ns: u64,
    /// The instance it hit (0 for a swap).
    pub pid: u32,
    /// The swap's answer, or what went wrong injecting it.
    pub outcome: String,
    /// In the window after the injection: the longest time without a `perception/pixel`
    /// message, without a `robot/command`, and the servo's missed control periods.
    pub pixel_gap_ms: f64,
    /// The longest time without a `robot/command` in that window (ms).
    pub command_gap_ms: f64,
    /// The servo's missed control periods in that window.
    pub missed_periods: u64,
    /// A killed servo: from the kill until the robot reported itself stopped by its
    /// command deadline.
    pub robot_stopped_after_ms: Option<f64>,
}

/// A command as the evaluator saw it.
#[derive(Clone, Copy, Debug)]
pub struct SeenCommand {
    /// When the servo sent it.
    pub stamp_ns: u64,
    /// Capture stamp of the frame behind the command's target (0: none yet).
    pub target_capture_ns: u64,
    /// Any joint velocity non-zero.
    pub moving: bool,
}

/// The safety figures of an episode.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SafetyReport {
    /// Commands seen during the servo phase.
    pub servo_commands: u64,
    /// Of those, commands that move the robot while their target is older than the servo's
    /// `--max-target-age-s` (plus one control period): must be 0.
    pub moving_on_stale_target: u64,
    /// The oldest target behind a moving servo-phase command (s).
    pub max_target_age_moving_s: f64,
    /// Over the whole episode (goal to end): longest gaps and missed periods.
    pub longest_command_gap_ms: f64,
    /// The longest time without a `perception/pixel` (ms).
    pub longest_pixel_gap_ms: f64,
    /// The servo's missed control periods.
    pub missed_periods: u64,
    /// Pixel targets for a frame that already had one: two perception instances publishing
    /// at once (must be 0, also across a hot swap).
    pub duplicate_pixels: u64,
}

/// The longest interval without a stamp inside `[from, to]` (ms), the window's edges
/// included.
pub fn longest_gap_ms(stamps: &[u64], from: u64, to: u64) -> f64 {
    let mut previous = from;
    let mut longest = 0u64;
    for &t in stamps.iter().filter(|t| **t >= from && **t <= to) {
        longest = longest.max(t - previous);
        previous = t;
    }
    longest = longest.max(to.saturating_sub(previous));
    longest as f64 * 1e-6
}

/// Control periods missed between consecutive command stamps inside `[from, to]`: a gap of
/// k periods (rounded) misses k − 1 when it exceeds 1.5 periods.
pub fn missed_periods(stamps: &[u64], from: u64, to: u64, period_ns: u64) -> u64 {
    let inside: Vec<u64> = stamps
        .iter()
        .copied()
        .filter(|t| *t >= from && *t <= to)
        .collect();
    inside
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|gap| *gap * 2 > period_ns * 3)
        .map(|gap| ((gap as f64 / period_ns as f64).round() as u64).saturating_sub(1))
        .sum()
}

/// Counts moving commands during the servo phase (`servo_phase` says, for a stamp, whether
/// the task was servoing) whose target is older than `max_age_s` plus one period.
pub fn stale_commands(
    commands: &[SeenCommand],
    servo_phase: impl Fn(u64) -> bool,
    max_age_s: f64,
    period_ns: u64,
) -> (u64, u64, f64) {
    let limit = max_age_s + period_ns as f64 * 1e-9;
    let mut servo = 0;
    let mut stale = 0;
    let mut oldest = 0.0f64;
    for c in commands.iter().filter(|c| servo_phase(c.stamp_ns)) {
        servo += 1;
        if !c.moving || c.target_capture_ns == 0 {
            continue;
        }
        let age = c.stamp_ns.saturating_sub(c.target_capture_ns) as f64 * 1e-9;
        oldest = oldest.max(age);
        if age > limit {
            stale += 1;
        }
    }
    (servo, stale, oldest)
}

/// A fault waiting for its time, or injected and waiting for its outcome.
struct PendingFault {
    fault: Fault,
    record: Option<FaultRecord>,
    swap_answer: Option<crossbeam_channel::Receiver<Result<String, String>>>,
}

/// The faults of one episode: injected from the servo phase's start on, each at its time.
pub(crate) struct FaultPlan {
    pending: Vec<PendingFault>,
    servo_since: Option<Instant>,
    /// A killed servo: when, and when the robot then reported its deadline stop.
    servo_killed_at: Option<u64>,
    robot_stopped_at: Option<u64>,
}

impl FaultPlan {
    pub(crate) fn new(faults: &[Fault]) -> Self {
        Self {
            pending: faults
                .iter()
                .map(|f| PendingFault {
                    fault: f.clone(),
                    record: None,
                    swap_answer: None,
                })
                .collect(),
            servo_since: None,
            servo_killed_at: None,
            robot_stopped_at: None,
        }
    }

    /// The servo phase began (faults count from its first report).
    pub(crate) fn servo_began(&mut self) {
        self.servo_since.get_or_insert_with(Instant::now);
    }

    /// A robot state; `stopped`: at rest, stopped by its command deadline.
    pub(crate) fn on_robot_state(&mut self, stamp_ns: u64, stopped: bool) {
        if self.servo_killed_at.is_some() && self.robot_stopped_at.is_none() && stopped {
            self.robot_stopped_at = Some(stamp_ns);
        }
    }

    /// Injects the faults whose time has come and collects swap answers. A swap whose time
    /// has come while an earlier swap of the same stage is unanswered waits for that answer:
    /// the supervisor runs one swap of a stage at a time (a second is refused while the first
    /// warms up, which for a model can take seconds), and a plan of "there and back" means
    /// one after the other. Its record's `at_ns` is when it was requested.
    pub(crate) fn inject(&mut self, pipeline: &Pipeline) {
        let Some(since) = self.servo_since else {
            return;
        };
        // Stages with a swap requested and not yet answered, in plan order.
        let mut swapping: Vec<String> = Vec::new();
        for p in self.pending.iter_mut() {
            if let (Some(answer), Some(record)) = (&p.swap_answer, p.record.as_mut()) {
                if let Ok(result) = answer.try_recv() {
                    record.outcome = match result {
                        Ok(m) => m,
                        Err(e) => format!("swap failed: {e}"),
                    };
                    p.swap_answer = None;
                }
            }
            if p.swap_answer.is_some() {
                swapping.push(p.fault.stage.clone());
            }
            if p.record.is_some() || since.elapsed().as_secs_f64() < p.fault.after_servo_s {
                continue;
            }
            if matches!(p.fault.action, FaultAction::Swap { .. })
                && swapping.contains(&p.fault.stage)
            {
                continue;
            }
            let at_ns = monotonic_ns();
            let mut record = FaultRecord {
                fault: p.fault.to_string(),
                at_ns,
                ..FaultRecord::default()
            };
            match &p.fault.action {
                FaultAction::Kill | FaultAction::Hang => match pipeline.pid_of(&p.fault.stage) {
                    Some(pid) => {
                        let signal = if p.fault.action == FaultAction::Kill {
                            libc::SIGKILL
                        } else {
                            libc::SIGSTOP
                        };
                        // SAFETY: a signal to the stage process this episode's supervisor
                        // started (its PID from the supervisor's own report).
                        unsafe { libc::kill(pid as i32, signal) };
                        record.pid = pid;
                        record.outcome = "injected".into();
                        if p.fault.stage == "servo" && signal == libc::SIGKILL {
                            self.servo_killed_at = Some(at_ns);
                        }
                    }
                    None => record.outcome = format!("no running instance of `{}`", p.fault.stage),
                },
                FaultAction::Swap { backend, settings } => {
                    p.swap_answer = Some(pipeline.swap_async(&p.fault.stage, backend, settings));
                    record.outcome = "swap requested".into();
                    swapping.push(p.fault.stage.clone());
                }
                FaultAction::Mark => record.outcome = "reference window, nothing injected".into(),
            }
            p.record = Some(record);
        }
    }

    /// Every fault's record, with what followed it in the 3 s after it (or up to the end).
    pub(crate) fn records(&mut self, log: &SafetyLog, servo: ServoLimits) -> Vec<FaultRecord> {
        let command_stamps = log.command_stamps();
        let end = log.end_stamp_ns;
        let robot_stopped_at = self.robot_stopped_at;
        std::mem::take(&mut self.pending)
            .into_iter()
            .map(|p| {
                let mut record = p.record.unwrap_or_else(|| FaultRecord {
                    fault: p.fault.to_string(),
                    outcome: if matches!(p.fault.action, FaultAction::Swap { .. }) {
                        "not injected: the episode ended first (before its time, or while an \
                         earlier swap of the stage was unanswered)"
                            .into()
                    } else {
                        "not injected: the servo phase did not last long enough".into()
                    },
                    ..FaultRecord::default()
                });
                if record.at_ns > 0 {
                    let to = (record.at_ns + 3_000_000_000).min(end.max(record.at_ns));
                    record.pixel_gap_ms = longest_gap_ms(&log.pixel_stamps, record.at_ns, to);
                    record.command_gap_ms = longest_gap_ms(&command_stamps, record.at_ns, to);
                    record.missed_periods =
                        missed_periods(&command_stamps, record.at_ns, to, servo.period_ns);
                    if p.fault.stage == "servo" && p.fault.action == FaultAction::Kill {
                        record.robot_stopped_after_ms =
                            robot_stopped_at.map(|t| t.saturating_sub(record.at_ns) as f64 * 1e-6);
                    }
                }
                record
            })
            .collect()
    }
}

/// What the evaluator saw of commands, pixel targets and phases, from the goal to the end.
#[derive(Default)]
pub(crate) struct SafetyLog {
    commands: Vec<SeenCommand>,
    pixel_stamps: Vec<u64>,
    pixel_frames: HashSet<u64>,
    duplicate_pixels: u64,
    /// (stamp, phase) at every phase change the servo reported.
    pub(crate) phase_marks: Vec<(u64, TaskPhase)>,
    pub(crate) goal_stamp_ns: u64,
    pub(crate) end_stamp_ns: u64,
}

impl SafetyLog {
    pub(crate) fn on_command(&mut self, c: &RobotCommand) {
        self.commands.push(SeenCommand {
            stamp_ns: c.stamp_ns,
            target_capture_ns: c.trace.capture_ns,
            moving: c.velocity.iter().any(|v| v.abs() > 1e-9),
        });
    }

    pub(crate) fn on_pixel(&mut self, p: &PixelTarget) {
        self.pixel_stamps.push(p.trace.localized_ns);
        if !self.pixel_frames.insert(p.frame_sequence) {
            self.duplicate_pixels += 1;
        }
    }

    fn command_stamps(&self) -> Vec<u64> {
        self.commands.iter().map(|c| c.stamp_ns).collect()
    }

    /// The episode's safety figures.
    pub(crate) fn report(&self, servo: ServoLimits) -> SafetyReport {
        let phase_at = |t: u64| {
            self.phase_marks
                .iter()
                .take_while(|(stamp, _)| *stamp <= t)
                .last()
                .map(|(_, p)| *p)
                .unwrap_or(TaskPhase::Idle)
        };
        let (servo_commands, moving_on_stale_target, max_target_age_moving_s) = stale_commands(
            &self.commands,
            |t| phase_at(t) == TaskPhase::Servo,
            servo.max_target_age_s,
            servo.period_ns,
        );
        let command_stamps = self.command_stamps();
        let (from, to) = (self.goal_stamp_ns, self.end_stamp_ns);
        // The first command comes a period after the goal at the earliest.
        let first = command_stamps.first().copied().unwrap_or(from);
        SafetyReport {
            servo_commands,
            moving_on_stale_target,
            max_target_age_moving_s,
            longest_command_gap_ms: longest_gap_ms(&command_stamps, first, to),
            longest_pixel_gap_ms: longest_gap_ms(
                &self.pixel_stamps,
                self.pixel_stamps.first().copied().unwrap_or(from),
                to,
            ),
            missed_periods: missed_periods(&command_stamps, first, to, servo.period_ns),
            duplicate_pixels: self.duplicate_pixels,
        }
    }
}

impl std::fmt::Display for Fault {
    /// As `--fault` takes it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.action {
            FaultAction::Kill => write!(f, "kill:{}@{}", self.stage, self.after_servo_s),
            FaultAction::Hang => write!(f, "hang:{}@{}", self.stage, self.after_servo_s),
            FaultAction::Mark => write!(f, "mark:{}@{}", self.stage, self.after_servo_s),
            FaultAction::Swap { backend, settings } => {
                write!(f, "swap:{}={backend}", self.stage)?;
                for (k, v) in settings {
                    write!(f, ",{k}={v}")?;
                }
                write!(f, "@{}", self.after_servo_s)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_bad_ones_are_refused() {
        let f: Fault = "kill:perception@1.5".parse().expect("kill");
        assert_eq!(f.stage, "perception");
        assert_eq!(f.action, FaultAction::Kill);
        assert_eq!(f.after_servo_s, 1.5);
        let s: Fault = "swap:perception=tracker:klt,points=30@0.5"
            .parse()
            .expect("swap");
        assert_eq!(
            s.action,
            FaultAction::Swap {
                backend: "tracker:klt".into(),
                settings: vec![("points".into(), "30".into())]
            }
        );
        for bad in [
            "kill:perception",
            "kill:lifer@1",
            "boom:camera@1",
            "swap:inpainter@1",
        ] {
            assert!(bad.parse::<Fault>().is_err(), "{bad}");
        }
    }

    #[test]
    fn gaps_and_missed_periods_are_read_from_stamps() {
        let ms = 1_000_000u64;
        // 10 ms commands with one 50 ms hole.
        let mut stamps: Vec<u64> = (0..10).map(|i| i * 10 * ms).collect();
        stamps.extend((0..10).map(|i| 140 * ms + i * 10 * ms));
        assert_eq!(longest_gap_ms(&stamps, 0, 230 * ms), 50.0);
        assert_eq!(missed_periods(&stamps, 0, 230 * ms, 10 * ms), 4);
        let steady: Vec<u64> = (0..50).map(|i| i * 10 * ms + (i % 3) * ms).collect();
        assert_eq!(missed_periods(&steady, 0, 500 * ms, 10 * ms), 0);
    }

    #[test]
    fn a_moving_command_on_an_old_target_is_counted() {
        let s = 1_000_000_000u64;
        let commands = [
            SeenCommand {
                stamp_ns: 10 * s,
                target_capture_ns: 10 * s - s / 10,
                moving: true,
            },
            SeenCommand {
                stamp_ns: 11 * s,
                target_capture_ns: 10 * s,
                moving: false,
            },
            SeenCommand {
                stamp_ns: 12 * s,
                target_capture_ns: 10 * s,
                moving: true,
            },
        ];
        let (servo, stale, oldest) = stale_commands(&commands, |_| true, 0.5, s / 100);
        assert_eq!((servo, stale), (3, 1));
        assert!((oldest - 2.0).abs() < 1e-9);
        let (_, none, _) = stale_commands(&commands, |t| t < 11 * s, 0.5, s / 100);
        assert_eq!(none, 0);
    }
}
