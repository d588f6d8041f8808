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
