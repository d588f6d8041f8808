//! Which topics a bridge can carry, and the message type of each.

use std::fmt;

/// The message type of a topic the bridge carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MessageKind {
    /// `camera/rgbd`: [`shm_types::RgbdFrame`].
    RgbdFrame,
    /// `inpainter/frame`: [`shm_types::InpaintedFrame`].
    InpaintedFrame,
    /// `perception/pixel`: [`shm_types::PixelTarget`].
    PixelTarget,
    /// `lifter/point`: [`shm_types::PointTarget`].
    PointTarget,
    /// `robot/state`: [`shm_types::RobotState`].
    RobotState,
    /// `task/goal`: [`shm_types::TaskGoal`].
    TaskGoal,
    /// `task/status`: [`shm_types::TaskStatus`].
    TaskStatus,
    /// `<stage>/health`: [`shm_types::StageHealth`].
    StageHealth,
}

/// A topic the bridge was asked to carry that it does not.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[allow(missing_docs)] // the variants' messages say what they mean
pub enum TopicError {
    #[error("topic `{topic}` is not one the bridge carries; it carries {}", CARRIED.join(", "))]
    Unknown { topic: String },
    #[error("topic `{topic}` never crosses the bridge: {why}")]
    Refused { topic: String, why: &'static str },
    #[error("topic `{topic}` is both sent and received; each topic crosses one way")]
    BothWays { topic: String },
    #[error("at most {max} topics cross one bridge, {found} were given")]
    TooMany { max: usize, found: usize },
}

/// What `--send` and `--receive` take (`<stage>/health` for any stage).
pub const CARRIED: [&str; 8] = [
    "camera/rgbd",
    "inpainter/frame",
    "perception/pixel",
    "lifter/point",
    "robot/state",
    "task/goal",
    "task/status",
    "<stage>/health",
];

/// The message type of `topic` (relative to the pipeline's prefix).
pub fn kind_of(topic: &str) -> Result<MessageKind, TopicError> {
    let refused = |why| {
        Err(TopicError::Refused {
            topic: topic.to_string(),
            why,
        })
    };
    Ok(match topic {
        "camera/rgbd" => MessageKind::RgbdFrame,
        "inpainter/frame" => MessageKind::InpaintedFrame,
        "perception/pixel" => MessageKind::PixelTarget,
        "lifter/point" => MessageKind::PointTarget,
        "robot/state" => MessageKind::RobotState,
        "task/goal" => MessageKind::TaskGoal,
        "task/status" => MessageKind::TaskStatus,
        "robot/command" => {
            return refused(
                "the servo and the robot stay on one host, so that a lost link stops the robot by the command deadline instead of queueing motion",
            )
        }
        t if t.starts_with("sim/") => {
            return refused("simulator truth stays with the simulated robot and camera")
        }
        t if t.ends_with("/control") => {
            return refused("each host's supervisor controls only its own stages")
        }
        t if t.strip_suffix("/health").is_some_and(is_stage_name) => MessageKind::StageHealth,
        _ => {
            return Err(TopicError::Unknown {
                topic: topic.to_string(),
            })
        }
    })
}

fn is_stage_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// Which way a topic crosses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// From this host's iceoryx2 domain onto the wire.
    Send,
    /// From the wire into this host's domain.
    Receive,
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Direction::Send => "send",
            Direction::Receive => "receive",
        })
    }
}

/// One topic the bridge carries.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Route {
    /// The topic under the pipeline's prefix (`inpainter/frame`).
    pub topic: String,
    /// Its message type.
    pub kind: MessageKind,
    /// Which way it crosses.
    pub direction: Direction,
}

/// The routes of `send` and `receive`, checked: known topics, each one way, at most
/// [`shm_types::MAX_BRIDGE_TOPICS`].
pub fn routes(send: &[String], receive: &[String]) -> Result<Vec<Route>, TopicError> {
    let mut routes = Vec::new();
    for (topics, direction) in [(send, Direction::Send), (receive, Direction::Receive)] {
        for topic in topics {
            let topic = topic.trim().trim_matches('/').to_string();
            if routes.iter().any(|r: &Route| r.topic == topic) {
                return Err(TopicError::BothWays { topic });
            }
            routes.push(Route {
                kind: kind_of(&topic)?,
                topic,
                direction,
            });
        }
    }
    if routes.len() > shm_types::MAX_BRIDGE_TOPICS {
        return Err(TopicError::TooMany {
            max: shm_types::MAX_BRIDGE_TOPICS,
            found: routes.len(),
        });
    }
    Ok(routes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_remote_perception_topics_route_and_commands_never_do() {
        let r = routes(
            &strings(&[
                "inpainter/frame",
                "task/goal",
                "robot/state",
                "lifter/point",
            ]),
            &strings(&["perception/pixel", "perception/health"]),
        )
        .expect("routes");
        assert_eq!(r.len(), 6);
        assert_eq!(r[0].kind, MessageKind::InpaintedFrame);
        assert_eq!(r[5].kind, MessageKind::StageHealth);
        assert_eq!(r[5].direction, Direction::Receive);
        let e = routes(&strings(&["robot/command"]), &[]).expect_err("refused");
        assert!(e.to_string().contains("robot/command"), "{e}");
        assert!(matches!(
            routes(&strings(&["sim/world"]), &[]),
            Err(TopicError::Refused { .. })
        ));
        assert!(matches!(
            routes(&strings(&["perception/control"]), &[]),
            Err(TopicError::Refused { .. })
        ));
        let e = routes(&strings(&["camera/depth"]), &[]).expect_err("unknown");
        assert!(
            e.to_string().contains("inpainter/frame"),
            "lists what it carries: {e}"
        );
        assert!(matches!(
            routes(&strings(&["task/goal"]), &strings(&["task/goal"])),
            Err(TopicError::BothWays { .. })
        ));
        let nine = vec!["a/health".to_string(); 9]
            .iter()
            .enumerate()
            .map(|(i, _)| format!("s{i}/health"))
            .collect::<Vec<_>>();
        assert!(matches!(
            routes(&nine, &[]),
            Err(TopicError::TooMany { found: 9, .. })
        ));
    }
}
