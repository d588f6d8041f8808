//! The client side of the supervisor's control service (`svm status`, `svm swap`, `svm down`):
//! iceoryx2 request-response on `<prefix>/supervisor/control`, in the pipeline's own domain.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use shm_types::{
    ControlKind, ControlRequest, ControlResponse, SupervisedState, Text64, MAX_CONTROL_SETTINGS,
    MAX_SUPERVISED_STAGES,
};

use crate::{Endpoint, StageReport};

/// Why a request to the supervisor got no answer.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum ControlError {
    /// The domain or its iceoryx2 config is unusable.
    #[error(transparent)]
    Stage(#[from] svm_stage::StageError),
    /// No supervisor serves the pipeline's control service.
    #[error("no supervisor of pipeline `{prefix}` is running (`svm up` starts one)")]
    NotRunning {
        /// The pipeline's prefix.
        prefix: String,
    },
    /// iceoryx2 refused a step of the request.
    #[error("{what} on {service}: {message}")]
    Transport {
        /// What failed.
        what: &'static str,
        /// The control service.
        service: String,
        /// iceoryx2's error.
        message: String,
    },
    /// The supervisor's process ended before it answered.
    #[error("the supervisor went away before answering")]
    Gone,
    /// No answer within the timeout.
    #[error("the supervisor of `{prefix}` did not answer within {timeout_s:.0} s")]
    Timeout {
        /// The pipeline's prefix.
        prefix: String,
        /// How long the request waited.
        timeout_s: f64,
    },
}

/// Sends one request to the running supervisor of `endpoint` and waits up to `timeout` for
/// its answer.
pub fn request(
    endpoint: &Endpoint,
    request: &ControlRequest,
    timeout: Duration,
) -> Result<ControlResponse, ControlError> {
    let config = svm_stage::iceoryx_config(&endpoint.domain, endpoint.iceoryx2_config.as_deref())?;
    let service = shm_types::ServiceNames::new(&endpoint.prefix).supervisor_control();
    let transport = |what: &'static str| {
        let service = service.clone();
        move |e: &dyn std::fmt::Debug| ControlError::Transport {
            what,
            service,
            message: format!("{e:?}"),
        }
    };
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| transport("cannot create an iceoryx2 node")(&e))?;
    let name: ServiceName = service
        .as_str()
        .try_into()
        .map_err(|e| transport("invalid service name")(&e))?;
    let not_running = || ControlError::NotRunning {
        prefix: endpoint.prefix.clone(),
    };
    let factory = node
        .service_builder(&name)
        .request_response::<ControlRequest, ControlResponse>()
        .open()
        .map_err(|_| not_running())?;
    let client = factory
        .client_builder()
        .create()
        .map_err(|e| transport("cannot create a client")(&e))?;
    let pending = client
        .send_copy(*request)
        .map_err(|e| transport("cannot send")(&e))?;
    if pending.number_of_server_connections() == 0 {
        return Err(not_running());
    }
    let deadline = Instant::now() + timeout;
    // A short-lived CLI call: polling every 20 ms for the one answer costs nothing.
    while Instant::now() < deadline {
        if let Some(response) = pending
            .receive()
            .map_err(|e| transport("cannot receive")(&e))?
        {
            return Ok(*response);
        }
        if !pending.is_connected() {
            return Err(ControlError::Gone);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(ControlError::Timeout {
        prefix: endpoint.prefix.clone(),
        timeout_s: timeout.as_secs_f64(),
    })
}

/// A request of `kind` with nothing else in it (status, stop).
pub fn simple_request(kind: ControlKind) -> ControlRequest {
    ControlRequest {
        kind: kind.code(),
        ..ControlRequest::default()
    }
}

/// A [`ControlRequest`] for `svm swap`: `stage` to `backend`, with `key=value` settings.
pub fn swap_request(
    stage: &str,
    backend: &str,
    settings: &[String],
) -> Result<ControlRequest, String> {
    if settings.len() > MAX_CONTROL_SETTINGS {
        return Err(format!(
            "at most {MAX_CONTROL_SETTINGS} --set settings per swap"
        ));
    }
    let mut request = ControlRequest {
        kind: ControlKind::Swap.code(),
        setting_count: settings.len() as u32,
        stage: Text64::new(stage),
        backend: Text64::new(backend),
        ..ControlRequest::default()
    };
    for (slot, s) in request.settings.iter_mut().zip(settings) {
        if !s.contains('=') {
            return Err(format!("--set {s}: expected key=value"));
        }
        if s.len() > 64 {
            return Err(format!("--set {s}: longer than 64 bytes"));
        }
        *slot = Text64::new(s);
    }
    Ok(request)
}

/// The `key=value` settings of a request.
pub(crate) fn settings_of(request: &ControlRequest) -> Result<Vec<(String, String)>, String> {
    let n = (request.setting_count as usize).min(request.settings.len());
    request.settings[..n]
        .iter()
        .map(|t| {
            let text = t.as_str();
            text.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .filter(|(k, _)| !k.is_empty())
                .ok_or_else(|| format!("setting `{text}` is not key=value"))
        })
        .collect()
}

/// The stage rows of a supervisor's response.
pub fn response_rows(response: &ControlResponse) -> Vec<StageReport> {
    let n = (response.stage_count as usize).min(MAX_SUPERVISED_STAGES);
    response.stages[..n]
        .iter()
        .map(|s| StageReport {
            name: s.name.as_str().to_string(),
            backend: s.backend.as_str().to_string(),
            pid: s.pid,
            // Both ends are one build (the type names are versioned): an unknown state is
            // a corrupt sample, reported as the worst case.
            state: SupervisedState::try_from(s.state).unwrap_or(SupervisedState::Failed),
            restarts: s.restarts,
            restarts_in_window: s.restarts_in_window,
            last_event: s.last_event.as_str().to_string(),
        })
        .collect()
}

/// Where `svm up` records its PID, so that a second `svm up` of the same prefix is refused.
pub fn pidfile(prefix: &str) -> PathBuf {
    std::env::temp_dir().join(format!("svm-{prefix}.pid"))
}

/// Whether `pid` runs (a zombie has ended).
pub fn process_running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// Why `svm down` could not stop a pipeline.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum StopError {
    /// The stop request got no answer.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The supervisor answered but did not exit.
    #[error("the supervisor (pid {pid}) did not stop within {timeout_s:.0} s")]
    StillRunning {
        /// The supervisor's process.
        pid: u32,
        /// How long `svm down` waited.
        timeout_s: f64,
    },
}

/// Asks the supervisor of `endpoint` to stop every stage and exit, and waits until it has:
/// its pidfile is gone or its process has ended. Returns the supervisor's pid.
pub fn stop_pipeline(endpoint: &Endpoint) -> Result<u32, StopError> {
    let stop = simple_request(ControlKind::Stop);
    let response = request(endpoint, &stop, Duration::from_secs(5))?;
    let pid = response.supervisor_pid;
    let pid_path = pidfile(&endpoint.prefix);
    // The supervisor stops every stage (up to 5 s each for SIGTERM), removes its pidfile and
    // exits (or is a zombie until its parent reaps it).
    let timeout = Duration::from_secs(15);
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if !pid_path.exists() || !process_running(pid) {
            return Ok(pid);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Err(StopError::StillRunning {
        pid,
        timeout_s: timeout.as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swap_requests_carry_their_settings_and_refuse_bad_ones() {
        let r = swap_request("perception", "tracker:klt", &["points=30".into()]).expect("ok");
        assert_eq!(r.stage.as_str(), "perception");
        assert_eq!(
            settings_of(&r).expect("settings"),
            [("points".to_string(), "30".to_string())]
        );
        assert!(swap_request("perception", "x", &["points".into()]).is_err());
        let many: Vec<String> = (0..9).map(|i| format!("k{i}=v")).collect();
        assert!(swap_request("perception", "x", &many).is_err());
    }

    #[test]
    fn this_process_runs_and_a_free_pid_does_not() {
        assert!(process_running(std::process::id()));
        assert!(!process_running(u32::MAX - 1));
    }
}
