//! What an episode collects for `svm bench pipeline`: every servo command (its trace
//! carries the stamps of the frame it acts on), the stages' last heartbeats, and each stage
//! process's CPU time over the measured window.

use shm_types::{BridgeLink, RobotCommand, StageHealth};

/// What an episode collects when telemetry is on.
#[derive(Clone, Debug, Default)]
pub struct Telemetry {
    /// Every servo command from the goal to the end: its stamp and trace.
    pub commands: Vec<RobotCommand>,
    /// The last heartbeat of each stage.
    pub health: Vec<(String, StageHealth)>,
    /// The bridge stage's last link report, when the pipeline has one (`svm bench bridge`).
    pub bridge: Option<BridgeLink>,
    /// CPU time (s) of each stage process over the measured window.
    pub cpu_s: Vec<(String, f64)>,
    /// The measured window: from the goal to the end (s).
    pub window_s: f64,
}

/// CPU time (user + system, seconds) of a process so far, from `/proc/PID/stat`.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) start at field 3.
    let rest = &text[text.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (ticks > 0.0).then(|| (utime + stime) / ticks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_of_this_process_is_readable() {
        let s = cpu_seconds(std::process::id()).expect("/proc/self/stat");
        assert!(s >= 0.0);
    }
}
