//! Tests of the simulated world through its public API.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use svm_kinematics::StretchKinematics;
use svm_sim::geometry::{Role, Shape, Solid, TriangleSoup};
use svm_sim::material::{Material, MaterialKind};
use svm_sim::render::{Lighting, RenderRequest, NO_OWNER};
use svm_sim::{
    camera_of, Frame, GripperModel, Imperfections, Renderer, Scene, SceneSpec, TaskFamily,
    VelocityCommand, World,
};

fn spec() -> SceneSpec {
    match SceneSpec::default_spec() {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

fn robot() -> (Arc<StretchKinematics>, Arc<GripperModel>) {
    let k = match StretchKinematics::load_default() {
        Ok(k) => Arc::new(k),
        Err(e) => panic!("{e}"),
    };
    let g = match GripperModel::load(&k) {
        Ok(g) => Arc::new(g),
        Err(e) => panic!("{e}"),
    };
    (k, g)
}

fn world(family: TaskFamily, seed: u64, perfect: bool) -> World {
    let spec = spec();
    let (k, g) = robot();
    let result = if perfect {
        Scene::generate(&spec, family, seed, &k)
            .map_err(svm_sim::world::WorldError::from)
            .and_then(|scene| World::with_scene(&spec, scene, Imperfections::none(), k, g))
    } else {
        World::new(&spec, family, seed, k, g)
    };
    match result {
        Ok(w) => w,
        Err(e) => panic!("{e}"),
    }
}

fn std_dev(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn imperfections_follow_the_design_defaults() {
    let spec = spec().imperfections;
    let draws: Vec<Imperfections> = (0..4000).map(|s| Imperfections::sample(&spec, s)).collect();
    let check = |name: &str, xs: Vec<f64>, sigma: f64| {
        let (mean, sd) = std_dev(&xs);
        assert!(
            (sd / sigma - 1.0).abs() < 0.06,
            "{name}: sd {sd} vs {sigma}"
        );
        assert!(mean.abs() < 0.1 * sigma, "{name}: mean {mean}");
    };
    for axis in 0..3 {
        check(
            "camera rotation",
            draws.iter().map(|d| d.camera_rotation_rad[axis]).collect(),
            1f64.to_radians(),
        );
        check(
            "camera translation",
            draws.iter().map(|d| d.camera_translation_m[axis]).collect(),
            0.002,
        );
        check(
            "wrist offset",
            draws.iter().map(|d| d.wrist_offsets_rad[axis]).collect(),
            0.5f64.to_radians(),
        );
    }
    check(
        "base scale",
        draws.iter().map(|d| d.base_scale).collect(),
        0.03,
    );
    check(
        "heading drift",
        draws.iter().map(|d| d.heading_drift_per_m).collect(),
        5f64.to_radians(),
    );
    let (backlash, _) = std_dev(&draws.iter().map(|d| d.lift_backlash_m).collect::<Vec<_>>());
    assert!((backlash - 0.002).abs() < 0.0001, "{backlash}");
    let (sag, _) = std_dev(&draws.iter().map(|d| d.arm_sag_per_m).collect::<Vec<_>>());
    assert!((sag - 0.015).abs() < 0.0005, "{sag}");
    // Same seed, same draw; another seed, another draw.
    assert_eq!(
        Imperfections::sample(&spec, 5),
        Imperfections::sample(&spec, 5)
    );
    assert_ne!(
        Imperfections::sample(&spec, 5),
        Imperfections::sample(&spec, 6)
    );
}

#[test]
fn scenes_are_deterministic_per_seed() {
    let spec = spec();
    let (k, _) = robot();
    for family in TaskFamily::ALL {
        let json = |seed| {
            let scene = Scene::generate(&spec, family, seed, &k).map_err(|e| e.to_string());
            serde_json::to_string(
                &scene
                    .map(|s| (s.solids, s.materials, s.target, s.start))
                    .ok(),
            )
            .unwrap_or_default()
        };
        assert_eq!(json(7), json(7), "{family}");
        assert_ne!(json(7), json(8), "{family}");
    }
}

/// Over many seeds: the start pose puts the target 20–40 cm ahead of the camera, near the
/// image centre, and the target is what the camera sees at its pixel.
#[test]
fn start_pose_shows_the_target() {
    let spec = spec();
    let (k, g) = robot();
    for family in TaskFamily::ALL {
        let mut visible = 0;
        let seeds = 12;
        for seed in 0..seeds {
            let mut w = match World::new(&spec, family, seed, k.clone(), g.clone()) {
                Ok(w) => w,
                Err(e) => panic!("{family}/{seed}: {e}"),
            };
            let camera = w.true_odom_from_camera();
            let in_camera = camera.inverse() * w.scene.target.point;
            assert!(
                in_camera.coords.norm() > 0.18 && in_camera.coords.norm() < 0.43,
                "{family}/{seed}: {in_camera:?}"
            );
            let Some([u, v]) = w.target_pixel() else {
                panic!("{family}/{seed}: target behind the camera");
            };
            assert!(
                (u - 320.0).abs() < 110.0 && (v - 240.0).abs() < 110.0,
                "{family}/{seed}: pixel ({u}, {v})"
            );
            let mut frame = Frame::new(640, 480, spec.camera.depth_scale_m);
            w.render(&mut frame);
            let owner = frame.owner[(v.round() as usize) * 640 + u.round() as usize];
            if owner != NO_OWNER
                && (owner as usize) < w.scene.solids.len()
                && w.scene.solids[owner as usize].object == w.scene.target.object
            {
                visible += 1;
            }
        }
        // The closed fingertips may hide the target in a few start poses, as on the robot.
        assert!(
            visible * 10 >= seeds * 7,
            "{family}: target visible at its pixel in {visible}/{seeds}"
        );
    }
}

#[test]
fn gripper_occupies_the_bottom_of_the_image() {
    for family in TaskFamily::ALL {
        let mut w = world(family, 3, false);
        let mut frame = Frame::new(640, 480, 0.0001);
        w.render(&mut frame);
        let fraction = |rows: std::ops::Range<usize>| {
            let n = rows.len() * 640;
            let count: usize = rows
                .map(|y| {
                    frame.gripper_mask[y * 640..(y + 1) * 640]
                        .iter()
                        .filter(|&&m| m > 0)
                        .count()
                })
                .sum();
            count as f64 / n as f64
        };
        assert_eq!(fraction(0..160), 0.0, "{family}: gripper in the top third");
        assert!(
            fraction(320..480) > 0.12,
            "{family}: bottom third {:.3}",
            fraction(320..480)
        );
        // Where the mask is set, depth is near (under 25 cm) or invalid (under 7 cm).
        for i in 0..frame.gripper_mask.len() {
            if frame.gripper_mask[i] > 0 {
                assert!(
                    frame.true_depth[i] < 0.25,
                    "{family}: gripper pixel at {} m",
                    frame.true_depth[i]
                );
                if frame.true_depth[i] < 0.069 {
                    assert_eq!(frame.depth[i], 0);
                }
            }
        }
    }
}

/// A scene of one box, seen by a camera at the odom origin looking along +z.
fn render_box(center_z: f64, half: [f64; 3]) -> (Frame, SceneSpec) {
    let spec = spec();
    let solid = Solid {
        shape: Shape::Box { half },
        odom_from_solid: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, center_z),
            UnitQuaternion::identity(),
        ),
        material: 0,
        role: Role::Static,
        object: 0,
    };
    let mut soup = TriangleSoup::default();
    solid.tessellate(0, &mut soup);
    let material = Material {
        kind: MaterialKind::Paint,
        base: [0.5, 0.5, 0.5],
        accent: [0.0; 3],
        frequency: 100.0,
        seed: 1,
    };
    let mut frame = Frame::new(640, 480, spec.camera.depth_scale_m);
    let request = RenderRequest {
        intrinsics: camera_of(&spec.camera),
        camera: &spec.camera,
        odom_from_camera: Isometry3::identity(),
        scene: &soup,
        solid_from_odom: &[solid.odom_from_solid.inverse()],
        solid_material: &[material],
        robot: &[],
        lighting: Lighting {
            direction: Vector3::new(0.0, 0.0, -1.0),
            intensity: 0.8,
            ambient: 0.2,
        },
        noise_seed: 42,
    };
    Renderer::new().render(&request, &mut frame);
    (frame, spec)
}

#[test]
fn known_box_renders_to_expected_depth_and_footprint() {
    // A 10 cm × 6 cm face at 0.5 m: fx · 0.10 / 0.5 = 76.6 px wide, fy · 0.06 / 0.5 = 46 px tall.
    let (frame, spec) = render_box(0.52, [0.05, 0.03, 0.02]);
    let row: usize = (0..640)
        .filter(|&x| frame.owner[240 * 640 + x] == 0)
        .count();
    let col: usize = (0..480)
        .filter(|&y| frame.owner[y * 640 + 320] == 0)
        .count();
    let expected_w = spec.camera.fx * 0.10 / 0.5;
    let expected_h = spec.camera.fy * 0.06 / 0.5;
    assert!(
        (row as f64 - expected_w).abs() <= 1.0,
        "width {row} vs {expected_w}"
    );
    assert!(
        (col as f64 - expected_h).abs() <= 1.0,
        "height {col} vs {expected_h}"
    );
    // Left edge at cx − fx·0.05/0.5.
    let first = (0..640)
        .find(|&x| frame.owner[240 * 640 + x] == 0)
        .unwrap_or(0) as f64;
    assert!(
        (first - (spec.camera.cx - spec.camera.fx * 0.1)).abs() <= 1.0,
        "left edge {first}"
    );
    let mut depths: Vec<f64> = (0..480 * 640)
        .filter(|&i| frame.owner[i] == 0 && frame.depth[i] > 0)
        .map(|i| frame.depth[i] as f64 * frame.depth_scale_m)
        .collect();
    depths.sort_by(|a, b| a.total_cmp(b));
    let median = depths[depths.len() / 2];
    assert!((median - 0.5).abs() < 0.0005, "median depth {median}");
    assert!(
        frame.true_depth[240 * 640 + 320] > 0.4999 && frame.true_depth[240 * 640 + 320] < 0.5001
    );
    // Outside the box nothing was hit: no depth.
    assert_eq!(frame.depth[10 * 640 + 10], 0);
}

#[test]
fn depth_noise_and_dropout_follow_the_sensor_model() {
    // A wall 2 m wide at 0.6 m fills the image.
    let (frame, spec) = render_box(0.61, [1.0, 1.0, 0.01]);
    let cam = &spec.camera;
    let sigma = cam.depth_noise_base_m + cam.depth_noise_quadratic * 0.36;
    let errors: Vec<f64> = frame
        .depth
        .iter()
        .filter(|&&d| d > 0)
        .map(|&d| d as f64 * cam.depth_scale_m - 0.6)
        .collect();
    let (mean, sd) = std_dev(&errors);
    assert!(mean.abs() < 0.1 * sigma, "mean error {mean}");
    assert!((sd / sigma - 1.0).abs() < 0.1, "sd {sd} vs {sigma}");
    let dropped = frame.depth.iter().filter(|&&d| d == 0).count() as f64 / frame.depth.len() as f64;
    assert!(
        (dropped - cam.depth_dropout).abs() < 0.002,
        "dropout {dropped}"
    );
    // Beyond the valid range (1 m) depth is 0.
    let (far, _) = render_box(1.21, [1.0, 1.0, 0.01]);
    assert!(far.depth.iter().all(|&d| d == 0));
    assert!(far.true_depth.iter().all(|&z| z == 0.0 || z > 1.19));
    assert!(far.true_depth.iter().any(|&z| z > 1.19));
}

/// Joint velocities that move the push tip along `direction` (m/s), using base forward,
/// lift and arm.
fn tip_velocity(w: &World, direction: Vector3<f64>) -> VelocityCommand {
    let k = w.robot.kinematics();
    let jac = k.jacobian(
        &w.robot.reported(),
        k.links.grasp_center,
        &w.gripper().push_tip_in_grasp,
    );
    let cols = [0, 2, 3];
    let sub = Matrix3::from_fn(|r, c| jac[(r, cols[c])]);
    let q = sub
        .try_inverse()
        .map(|inv| inv * direction)
        .unwrap_or_default();
    let mut command = VelocityCommand::default();
    for (i, &c) in cols.iter().enumerate() {
        command.joints[c] = q[i];
    }
    command
}

/// Places the push tip `offset` from the target point (odom) by IK, then pushes along the
/// surface normal until contact.
fn push_at(
    family: TaskFamily,
    seed: u64,
    offset: Vector3<f64>,
) -> (World, Option<svm_sim::Contact>) {
    let mut w = world(family, seed, true);
    let k = w.robot.kinematics().clone();
    let target = w.scene.target.point + w.scene.target.normal * 0.01 + offset;
    let tip = w.gripper().push_tip_in_grasp;
    let start = w.robot.reported();
    let joints = k.solve_point(
        start,
        k.links.grasp_center,
        &tip,
        &target,
        [true, false, true, true, false, false, false],
        1e-5,
    );
    let joints = match joints {
        Ok(j) => j,
        Err(e) => panic!("{e}"),
    };
    if let Err(e) = w.set_joints(joints) {
        panic!("{e}");
    }
    let normal = w.scene.target.normal;
    let mut contact = None;
    for _ in 0..300 {
        let command = tip_velocity(&w, -normal * 0.02);
        if let Some(c) = w.step(&command, 0.01) {
            contact = Some(c);
            break;
        }
    }
    (w, contact)
}

#[test]
fn pushing_the_target_is_a_contact_and_a_success() {
    for family in [
        TaskFamily::LightButton,
        TaskFamily::BookPush,
        TaskFamily::ToggleSwitch,
    ] {
        let (w, contact) = push_at(family, 11, Vector3::zeros());
        let Some(contact) = contact else {
            panic!("{family}: no contact");
        };
        let judgement = w.judge_push(&contact);
        assert!(judgement.success, "{family}: {judgement:?}");
        assert!(judgement.error_m < 0.01, "{family}: {judgement:?}");
        // The tool stopped at the surface: no contact point lies deeper than one step.
        for (link, p) in &w.gripper().contact_points {
            let mut poses = Vec::new();
            w.robot.true_link_poses(&mut poses);
            let (d, _) = w.scene.signed_distance(&(poses[link.0] * p));
            assert!(d > -0.0005, "{family}: tool {d} m inside a surface");
        }
    }
}

#[test]
fn pushing_beside_the_target_fails() {
    for family in [TaskFamily::LightButton, TaskFamily::ToggleSwitch] {
        let w0 = world(family, 11, true);
        let u = w0.scene.target.region.u;
        let (w, contact) = push_at(family, 11, u * 0.05);
        let Some(contact) = contact else {
            panic!("{family}: no contact");
        };
        let judgement = w.judge_push(&contact);
        assert!(!judgement.success, "{family}: {judgement:?}");
    }
}

#[test]
fn grasps_are_judged_against_the_capture_region() {
    for family in [
        TaskFamily::KnobCabinet,
        TaskFamily::KnobDrawer,
        TaskFamily::HandleCabinet,
    ] {
        let mut w = world(family, 5, true);
        let k = w.robot.kinematics().clone();
        let region = w.scene.target.region;
        let judge_at = |w: &mut World, target: Point3<f64>| {
            let start = w.robot.reported();
            let joints = k.solve_point(
                start,
                k.links.grasp_center,
                &Point3::origin(),
                &target,
                [true, false, true, true, false, false, false],
                1e-5,
            );
            match joints.map(|j| w.set_joints(j)) {
                Ok(Ok(())) => w.judge_grasp(),
                other => panic!("{family}: {other:?}"),
            }
        };
        let inside = region.center - region.normal * 0.005;
        assert!(
            judge_at(&mut w, inside).success,
            "{family}: grasp at the target"
        );
        let beside = inside + region.v * (region.half_v + 0.01);
        assert!(
            !judge_at(&mut w, beside).success,
            "{family}: grasp beside the target"
        );
        let in_front = region.center + region.normal * (region.front + 0.01);
        assert!(
            !judge_at(&mut w, in_front).success,
            "{family}: grasp in front of the target"
        );
    }
}

#[test]
fn commanded_velocities_respect_speed_and_acceleration_limits() {
    let mut w = world(TaskFamily::LightButton, 1, true);
    let limits = *w.robot.kinematics().limits();
    let mut command = VelocityCommand::default();
    command.joints[2] = -5.0; // lift down, far beyond its 0.15 m/s
    let lift0 = w.robot.reported().lift;
    assert!(lift0 > 0.5);
    w.step(&command, 0.01);
    let v = w.robot.velocity()[2];
    assert!(
        (v + limits.accel[2] * 0.01).abs() < 1e-12,
        "first step is acceleration-limited: {v}"
    );
    for _ in 0..200 {
        w.step(&command, 0.01);
    }
    let v = w.robot.velocity()[2];
    assert!(
        (v + limits.speed[2]).abs() < 1e-12,
        "cruise at the speed limit: {v}"
    );
    let lowered = lift0 - w.robot.reported().lift;
    assert!(lowered < limits.speed[2] * 2.02, "{lowered}");
    // At the joint limit the joint stops.
    let mut w = world(TaskFamily::LightButton, 1, true);
    command.joints[2] = 0.15;
    for _ in 0..300 {
        w.step(&command, 0.01);
    }
    assert_eq!(w.robot.reported().lift, limits.lift.max);
    assert_eq!(w.robot.velocity()[2], 0.0);
}

#[test]
fn true_state_differs_from_reported_by_the_imperfections() {
    let mut w = world(TaskFamily::BookPush, 9, false);
    let imperfections = w.robot.imperfections().clone();
    let start_true = w.robot.true_joints();
    let start_reported = w.robot.reported();
    assert!(
        (start_true.wrist_pitch - start_reported.wrist_pitch - imperfections.wrist_offsets_rad[1])
            .abs()
            < 1e-12
    );
    // Drive the base 20 cm forward: odometry says 20 cm, the truth is scaled and drifts.
    let mut command = VelocityCommand::default();
    command.joints[0] = 0.1;
    for _ in 0..200 {
        w.step(&command, 0.01);
    }
    command.joints[0] = 0.0;
    for _ in 0..100 {
        w.step(&command, 0.01);
    }
    let reported = w.robot.reported();
    let truth = w.robot.true_joints();
    let odo = reported.base_x - start_reported.base_x;
    let real = (truth.base_x - start_true.base_x).hypot(truth.base_y - start_true.base_y);
    assert!(
        (real / odo - (1.0 + imperfections.base_scale)).abs() < 1e-3,
        "{real} vs {odo}"
    );
    let drift = truth.base_theta - reported.base_theta;
    assert!(
        (drift - imperfections.heading_drift_per_m * odo * (1.0 + imperfections.base_scale)).abs()
            < 1e-3,
        "{drift}"
    );
    // Lift backlash: after moving up, the carriage lags the motor by half the dead band.
    let mut command = VelocityCommand::default();
    command.joints[2] = 0.05;
    for _ in 0..50 {
        w.step(&command, 0.01);
    }
    let lag = w.robot.reported().lift - w.robot.true_joints().lift;
    assert!(
        (lag - 0.5 * imperfections.lift_backlash_m).abs() < 1e-9,
        "{lag}"
    );
    // Arm sag lowers the camera compared with the nominal kinematics.
    let truth_camera = w.true_odom_from_camera();
    let perfect_camera = w
        .robot
        .kinematics()
        .odom_from_link(&w.robot.true_joints(), w.robot.kinematics().links.camera);
    assert!(truth_camera.translation.vector.z < perfect_camera.translation.vector.z);
}
