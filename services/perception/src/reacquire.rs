//! Picking up a clicked target after the tracker's process was restarted or swapped: the
//! tracker's state (its points, the frames before) died with the old process, and the click
//! was made on a frame long gone. The target is static in `odom`, and the lifter publishes
//! its last 3D estimate there; projected through the camera pose at the new frame's capture
//! time, it gives the pixel to start tracking from.

use nalgebra::{Isometry3, Point3};
use shm_types::{FrameHeader, PointTarget, TargetStatus, TaskGoal};

use svm_camera_model::Pinhole;

/// A goal sent this long before the frame that first sees it was sent before this instance
/// started: the click is stale, the robot has moved since.
pub const FRESH_GOAL_S: f64 = 0.5;

/// Whether `goal` is still fresh at a frame captured at `capture_ns`: its click can be used.
pub fn click_is_fresh(goal: &TaskGoal, capture_ns: u64) -> bool {
    capture_ns.saturating_sub(goal.stamp_ns) as f64 * 1e-9 <= FRESH_GOAL_S
}

/// Whether a frame may be searched or tracked for `goal`: a clicked target is tracked from the
/// clicked frame on (a frame numbered before it shows an earlier moment), a named target is
/// searched in frames captured after the goal was given (in simulation, an earlier frame may
/// show the scene before a `sim/reset`; on a robot this costs at most one frame).
pub fn frame_serves_goal(goal: &TaskGoal, header: &FrameHeader) -> bool {
    if goal.label.as_str().is_empty() {
        header.sequence >= goal.click_frame_sequence
    } else {
        header.capture_ns >= goal.stamp_ns
    }
}

/// How far (m) a clicked target's 3D estimate may move from the first one before the track is
/// taken to have run away. The object is static in odom: depth noise, the depth scale bias and
/// odometry errors move an honest estimate by 1–2 cm over an approach; a track caught on
/// something that moves with the camera moves it by the robot's travel.
pub const RUNAWAY_GATE_M: f64 = 0.05;

/// Watches a clicked target's 3D estimates for the one failure the 2D tracker cannot see by
/// itself: its points caught on something that moves with the camera (the push tool's tip
/// where the gripper mask does not cover it, a finger's edge), so that the target moves with
/// the robot and the servo chases it. The first estimate of the goal is the anchor; an estimate
/// further than the gate from it, captured after the last re-seat, says the track ran away,
/// and the tracker is started again where the anchor lies in the newest frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunawayGuard {
    gate_m: f64,
    anchor: Option<Point3<f64>>,
    /// Estimates captured up to here came from the track before the last re-seat.
    reseated_ns: u64,
}

impl RunawayGuard {
    /// A guard with no anchor yet.
    pub fn new(gate_m: f64) -> Self {
        Self {
            gate_m,
            anchor: None,
            reseated_ns: 0,
        }
    }

    /// The first estimate of the goal, if one arrived.
    pub fn anchor(&self) -> Option<Point3<f64>> {
        self.anchor
    }

    /// Takes the lifter's estimate (odom) of a frame captured at `capture_ns`; returns the
    /// anchor when this estimate ran away from it.
    pub fn check(&mut self, estimate: &Point3<f64>, capture_ns: u64) -> Option<Point3<f64>> {
        let Some(anchor) = self.anchor else {
            self.anchor = Some(*estimate);
            return None;
        };
        (capture_ns > self.reseated_ns && (estimate - anchor).norm() > self.gate_m)
            .then_some(anchor)
    }

    /// The tracker was started again on a frame captured at `capture_ns`: estimates from
    /// frames up to it still come from the old track.
    pub fn reseated(&mut self, capture_ns: u64) {
        self.reseated_ns = self.reseated_ns.max(capture_ns);
    }
}

/// The lifter's estimate of the target of `goal`, if it has one in odom.
pub fn odom_estimate(point: &PointTarget, goal: &TaskGoal) -> Option<Point3<f64>> {
    let usable = matches!(
        TargetStatus::try_from(point.status).ok(),
        Some(TargetStatus::Valid | TargetStatus::Occluded)
    );
    (point.goal_id == goal.goal_id && usable && point.point_odom != [0.0; 3])
        .then(|| Point3::from(point.point_odom))
}

/// The pixel of `point_odom` in a `width`×`height` frame taken from `odom_from_camera`;
/// `None` when it lies behind the camera or off the image.
pub fn project_into_frame(
    point_odom: &Point3<f64>,
    odom_from_camera: &Isometry3<f64>,
    camera: &Pinhole,
    width: usize,
    height: usize,
) -> Option<[f32; 2]> {
    let [u, v] = camera.project(&(odom_from_camera.inverse() * point_odom))?;
    (u >= 0.0 && v >= 0.0 && u < width as f64 && v < height as f64).then_some([u as f32, v as f32])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_that_runs_away_from_the_first_one_is_caught_once_per_reseat() {
        let mut guard = RunawayGuard::new(RUNAWAY_GATE_M);
        let first = Point3::new(0.1, -0.8, 1.0);
        assert_eq!(guard.check(&first, 10), None);
        assert_eq!(guard.anchor(), Some(first));
        // Honest drift (depth noise, odometry) stays inside the gate.
        assert_eq!(guard.check(&Point3::new(0.12, -0.79, 1.01), 20), None);
        // A track riding on the tool: the estimate moves with the robot.
        let away = Point3::new(0.1, -0.8, 1.07);
        assert_eq!(guard.check(&away, 30), Some(first));
        guard.reseated(35);
        // Estimates of frames before the re-seat are the old track's, not a new runaway.
        assert_eq!(guard.check(&away, 33), None);
        assert_eq!(guard.check(&away, 40), Some(first));
    }

    #[test]
    fn frames_before_the_goal_are_not_used_for_it() {
        let frame = |sequence, capture_ns| FrameHeader {
            sequence,
            capture_ns,
            ..FrameHeader::default()
        };
        let click = TaskGoal {
            goal_id: 1,
            stamp_ns: 1_000,
            click_frame_sequence: 50,
            ..TaskGoal::default()
        };
        assert!(
            !frame_serves_goal(&click, &frame(49, 2_000)),
            "before the click"
        );
        assert!(
            frame_serves_goal(&click, &frame(50, 900)),
            "the clicked frame"
        );
        assert!(frame_serves_goal(&click, &frame(51, 2_000)));
        let named = TaskGoal {
            goal_id: 2,
            stamp_ns: 1_000,
            label: shm_types::Text64::new("knob"),
            ..TaskGoal::default()
        };
        assert!(
            !frame_serves_goal(&named, &frame(10, 999)),
            "captured before the goal"
        );
        assert!(frame_serves_goal(&named, &frame(10, 1_000)));
    }
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    const CAMERA: Pinhole = Pinhole {
        width: 640,
        height: 480,
        fx: 383.0,
        fy: 383.0,
        cx: 320.0,
        cy: 240.0,
    };

    #[test]
    fn a_point_ahead_projects_through_the_camera_pose() {
        // Camera 1 m up the odom z axis, looking along odom x (optical z → odom x).
        let rotation = UnitQuaternion::from_basis_unchecked(&[
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(1.0, 0.0, 0.0),
        ]);
        let odom_from_camera = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), rotation);
        let ahead = Point3::new(0.4, 0.0, 1.0);
        let [u, v] =
            project_into_frame(&ahead, &odom_from_camera, &CAMERA, 640, 480).expect("in view");
        assert!(
            (u - 320.0).abs() < 1e-3 && (v - 240.0).abs() < 1e-3,
            "{u} {v}"
        );
        // 4 cm to the left in odom (+y) is 38.3 px left in the image at 0.4 m.
        let left = Point3::new(0.4, 0.04, 1.0);
        let [u, _] =
            project_into_frame(&left, &odom_from_camera, &CAMERA, 640, 480).expect("in view");
        assert!((u - (320.0 - 38.3)).abs() < 0.01, "{u}");
        let behind = Point3::new(-0.4, 0.0, 1.0);
        assert!(project_into_frame(&behind, &odom_from_camera, &CAMERA, 640, 480).is_none());
    }

    #[test]
    fn only_a_recent_goal_keeps_its_click() {
        let goal = TaskGoal {
            goal_id: 4,
            stamp_ns: 1_000_000_000,
            ..TaskGoal::default()
        };
        assert!(click_is_fresh(&goal, 1_200_000_000));
        assert!(!click_is_fresh(&goal, 3_000_000_000));
        let point = PointTarget {
            goal_id: 4,
            status: TargetStatus::Valid.code(),
            point_odom: [0.5, 0.1, 0.9],
            ..PointTarget::default()
        };
        assert!(odom_estimate(&point, &goal).is_some());
        let other_goal = PointTarget {
            goal_id: 3,
            ..point
        };
        assert!(odom_estimate(&other_goal, &goal).is_none());
        let invalid = PointTarget {
            status: TargetStatus::Invalid.code(),
            ..point
        };
        assert!(odom_estimate(&invalid, &goal).is_none());
    }
}
