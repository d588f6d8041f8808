//! Tests of the simulated world through its public API.

// A test file: its helpers may panic on a broken fixture, as its tests do.
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use svm_kinematics::StretchKinematics;
use svm_sim::geometry::{Role, Shape, Solid, TriangleSoup};
use svm_sim::material::{Material, MaterialKind};
use svm_sim::render::{Lighting, RenderRequest, NO_OWNER};
use svm_sim::robot::DepthModel;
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

/// Version 3 (`config/scenes/v3.toml`): every family starts from DESIGN §5.2's near starts,
/// which the tests of the start view and of a squared grasp's geometry are written for.
fn v3_spec() -> SceneSpec {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenes/v3.toml");
    match SceneSpec::load(&path) {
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
    world_from(&spec(), family, seed, perfect)
}

fn world_from(spec: &SceneSpec, family: TaskFamily, seed: u64, perfect: bool) -> World {
    let (k, g) = robot();
    let result = if perfect {
        Scene::generate(spec, family, seed, &k)
            .map_err(svm_sim::world::WorldError::from)
            .and_then(|scene| World::with_scene(spec, scene, Imperfections::none(), k, g))
    } else {
        World::new(spec, family, seed, k, g)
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
            0.003,
        );
        check(
            "grasp centre",
            draws.iter().map(|d| d.grasp_offset_m[axis]).collect(),
            0.002,
        );
        check(
            "push tool",
            draws.iter().map(|d| d.push_tool_offset_m[axis]).collect(),
            0.003,
        );
        check(
            "wrist offset",
            draws.iter().map(|d| d.wrist_offsets_rad[axis]).collect(),
            0.5f64.to_radians(),
        );
    }
    for axis in 0..2 {
        check(
            "push tool tilt",
            draws.iter().map(|d| d.push_tool_tilt_rad[axis]).collect(),
            2f64.to_radians(),
        );
    }
    check(
        "depth scale",
        draws.iter().map(|d| d.depth.scale - 1.0).collect(),
        0.01,
    );
    for (name, xs, sigma) in [
        (
            "base scale",
            draws.iter().map(|d| d.base_scale).collect::<Vec<_>>(),
            0.04,
        ),
        (
            "rotation scale",
            draws.iter().map(|d| d.rotation_scale).collect(),
            0.05,
        ),
        (
            "lift scale",
            draws.iter().map(|d| d.lift_scale).collect(),
            0.003,
        ),
        (
            "arm scale",
            draws.iter().map(|d| d.arm_scale).collect(),
            0.005,
        ),
        (
            "heading drift",
            draws.iter().map(|d| d.heading_drift_per_m).collect(),
            5f64.to_radians(),
        ),
    ] {
        check(name, xs, sigma);
    }
    let mean =
        |f: &dyn Fn(&Imperfections) -> f64| std_dev(&draws.iter().map(f).collect::<Vec<_>>()).0;
    let close = |name: &str, got: f64, want: f64| {
        assert!((got / want - 1.0).abs() < 0.03, "{name}: {got} vs {want}");
    };
    close("lift backlash", mean(&|d| d.lift_backlash_m), 0.002);
    close("arm backlash", mean(&|d| d.arm_backlash_m), 0.003);
    close("arm sag", mean(&|d| d.arm_sag_per_m), 0.03);
    close(
        "wrist backlash",
        mean(&|d| d.wrist_backlash_rad),
        0.25f64.to_radians(),
    );
    close(
        "turn slip",
        mean(&|d| d.turn_slip_per_rad.abs()),
        0.002 / 10f64.to_radians(),
    );
    let first = &draws[0];
    assert_eq!(first.base_dead_band_m, 0.003);
    assert!((first.rotation_dead_band_rad - 0.5f64.to_radians()).abs() < 1e-12);
    assert_eq!(first.depth.noise_quadratic, 0.012);
    assert_eq!(first.depth.metal_dropout, 0.05);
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

/// A world of `family`/`seed` with exactly the given imperfections.
fn world_with(family: TaskFamily, seed: u64, imperfections: Imperfections) -> World {
    let spec = spec();
    let (k, g) = robot();
    let result = Scene::generate(&spec, family, seed, &k)
        .map_err(svm_sim::world::WorldError::from)
        .and_then(|scene| World::with_scene(&spec, scene, imperfections, k, g));
    match result {
        Ok(w) => w,
        Err(e) => panic!("{e}"),
    }
}

/// Runs `joint` at `speed` for `seconds`, then lets it stop; the world keeps no contact
/// (the moves here are small and away from the scene).
fn move_joint(w: &mut World, joint: usize, speed: f64, seconds: f64) {
    let mut command = VelocityCommand::default();
    command.joints[joint] = speed;
    for _ in 0..(seconds / 0.01).round() as usize {
        w.robot.step(&command, 0.01);
    }
    command.joints[joint] = 0.0;
    for _ in 0..100 {
        w.robot.step(&command, 0.01);
    }
}

/// The same motion with and without one imperfection: the reported states agree, the truths
/// differ. Returns (reported travel, true travel with, true travel without) of `measure`.
fn with_and_without(
    imperfect: Imperfections,
    motion: &dyn Fn(&mut World),
    measure: &dyn Fn(&svm_kinematics::StretchJoints) -> f64,
) -> (f64, f64, f64) {
    let mut on = world_with(TaskFamily::BookPush, 9, imperfect);
    let mut off = world_with(TaskFamily::BookPush, 9, Imperfections::none());
    let (t0_on, t0_off, r0) = (
        on.robot.true_joints(),
        off.robot.true_joints(),
        off.robot.reported(),
    );
    motion(&mut on);
    motion(&mut off);
    assert_eq!(
        on.robot.reported(),
        off.robot.reported(),
        "the reported state ignores the imperfection"
    );
    let reported = measure(&off.robot.reported()) - measure(&r0);
    (
        reported,
        measure(&on.robot.true_joints()) - measure(&t0_on),
        measure(&off.robot.true_joints()) - measure(&t0_off),
    )
}

#[test]
fn each_base_imperfection_acts_on_the_truth_only() {
    let x = |j: &svm_kinematics::StretchJoints| j.base_x;
    let theta = |j: &svm_kinematics::StretchJoints| j.base_theta;
    let y = |j: &svm_kinematics::StretchJoints| j.base_y;
    // Translation scale: 20 cm forward travel 4 % further.
    let imp = Imperfections {
        base_scale: 0.04,
        ..Imperfections::none()
    };
    let (rep, on, off) = with_and_without(imp, &|w| move_joint(w, 0, 0.1, 2.0), &x);
    assert!(rep > 0.19 && (off - rep).abs() < 1e-9, "{rep} {off}");
    assert!((on - rep * 1.04).abs() < 1e-6, "{on} vs {rep}");
    // Dead band: a 2 mm move is not executed, a 10 mm one is, in full.
    let imp = Imperfections {
        base_dead_band_m: 0.003,
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp.clone(), &|w| move_joint(w, 0, 0.01, 0.15), &x);
    assert!(rep > 0.001 && rep < 0.003, "{rep}");
    assert_eq!(on, 0.0, "a {rep} m move is under the dead band");
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 0, 0.02, 0.5), &x);
    assert!(rep > 0.008 && (on - rep).abs() < 1e-9, "{rep} vs {on}");
    // Rotation scale: a 20° turn turns 5 % further.
    let imp = Imperfections {
        rotation_scale: 0.05,
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 1, 0.2, 1.7), &theta);
    assert!(rep > 0.3, "{rep}");
    assert!((on - rep * 1.05).abs() < 1e-6, "{on} vs {rep}");
    // Rotation dead band: a 0.3° turn is not executed.
    let imp = Imperfections {
        rotation_dead_band_rad: 0.5f64.to_radians(),
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 1, 0.02, 0.2), &theta);
    assert!(
        rep > 0.2f64.to_radians() && rep < 0.5f64.to_radians(),
        "{rep}"
    );
    assert_eq!(on, 0.0);
    // Sideways slip: 2 mm per 10° turned (the base starts with heading 0, so y is sideways).
    let slip = 0.002 / 10f64.to_radians();
    let imp = Imperfections {
        turn_slip_per_rad: slip,
        ..Imperfections::none()
    };
    let (rep, on, off) = with_and_without(imp, &|w| move_joint(w, 1, 0.2, 1.7), &y);
    assert_eq!((rep, off), (0.0, 0.0));
    let turned = 0.2 * 1.7;
    assert!(
        (on.abs() - slip * turned).abs() < 0.2 * slip * turned,
        "{on} vs {}",
        slip * turned
    );
    // Heading drift: 0.5° per 10 cm.
    let drift = 5f64.to_radians();
    let imp = Imperfections {
        heading_drift_per_m: drift,
        ..Imperfections::none()
    };
    let (_, on, off) = with_and_without(imp, &|w| move_joint(w, 0, 0.1, 2.0), &theta);
    assert_eq!(off, 0.0);
    let travelled = 0.1 * 2.0;
    assert!(
        (on - drift * travelled).abs() < 0.02 * drift * travelled,
        "{on}"
    );
}

#[test]
fn each_joint_imperfection_acts_on_the_truth_only() {
    let lift = |j: &svm_kinematics::StretchJoints| j.lift;
    let arm = |j: &svm_kinematics::StretchJoints| j.arm;
    let pitch = |j: &svm_kinematics::StretchJoints| j.wrist_pitch;
    // Scale errors: 0.3 % of lift travel, 0.5 % of arm travel.
    let imp = Imperfections {
        lift_scale: 0.003,
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 2, -0.1, 1.0), &lift);
    assert!((on - rep * 1.003).abs() < 1e-9, "{on} vs {rep}");
    let imp = Imperfections {
        arm_scale: 0.005,
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 3, 0.1, 1.0), &arm);
    assert!((on - rep * 1.005).abs() < 1e-9, "{on} vs {rep}");
    // Arm backlash: the error's sign follows the last direction.
    let imp = Imperfections {
        arm_backlash_m: 0.003,
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp.clone(), &|w| move_joint(w, 3, 0.1, 0.5), &arm);
    assert!(
        (rep - on - 0.0015).abs() < 1e-9,
        "extending lags by half: {rep} vs {on}"
    );
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 3, -0.1, 0.5), &arm);
    assert!(
        (on - rep - 0.0015).abs() < 1e-9,
        "retracting lags the other way: {rep} vs {on}"
    );
    // Lift backlash likewise.
    let imp = Imperfections {
        lift_backlash_m: 0.002,
        ..Imperfections::none()
    };
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 2, 0.05, 0.5), &lift);
    assert!((rep - on - 0.001).abs() < 1e-9, "{rep} vs {on}");
    // Wrist: encoder offset and backlash.
    let w_off = 0.5f64.to_radians();
    let imp = Imperfections {
        wrist_offsets_rad: [0.0, w_off, 0.0],
        wrist_backlash_rad: 0.25f64.to_radians(),
        ..Imperfections::none()
    };
    let w = world_with(TaskFamily::BookPush, 9, imp.clone());
    assert!(
        (w.robot.true_joints().wrist_pitch - w.robot.reported().wrist_pitch - w_off).abs() < 1e-12
    );
    let (rep, on, _) = with_and_without(imp, &|w| move_joint(w, 5, 0.2, 0.5), &pitch);
    assert!(
        (rep - on - 0.125f64.to_radians()).abs() < 1e-9,
        "{rep} vs {on}"
    );
}

#[test]
fn arm_sag_grows_with_extension_and_tilts_the_wrist_more() {
    let imp = Imperfections {
        arm_sag_per_m: 0.03,
        ..Imperfections::none()
    };
    let (drop_short, tilt_short) = imp.arm_sag(0.1);
    let (drop_long, tilt_long) = imp.arm_sag(0.4);
    assert!((drop_long - 0.012).abs() < 1e-12 && (drop_short - 0.003).abs() < 1e-12);
    assert!(tilt_long > 2.0 * tilt_short, "{tilt_short} {tilt_long}");
    // In the world: the camera drops by the sag and tilts down; the reported state is the same.
    let (k, _) = robot();
    for arm in [0.1, 0.4] {
        let mut on = world_with(TaskFamily::BookPush, 9, imp.clone());
        let mut off = world_with(TaskFamily::BookPush, 9, Imperfections::none());
        let joints = svm_kinematics::StretchJoints {
            arm,
            ..on.robot.reported()
        };
        on.set_joints(joints).unwrap();
        off.set_joints(joints).unwrap();
        let grasp_on = on.true_grasp_center();
        let grasp_off = off.true_grasp_center();
        let (drop, tilt) = imp.arm_sag(arm);
        let dz = grasp_off.z - grasp_on.z;
        // The grasp centre drops by the sag plus the tilt's lever from the wrist.
        assert!(
            dz > drop && dz < drop + tilt * 0.35,
            "arm {arm}: {dz} vs {drop} + tilt {tilt}"
        );
        let _ = &k;
    }
}

#[test]
fn tool_offsets_move_the_true_tool_and_the_drawn_fingers() {
    let imp = Imperfections {
        grasp_offset_m: [0.002, -0.002, 0.001],
        ..Imperfections::none()
    };
    let on = world_with(TaskFamily::KnobCabinet, 2, imp);
    let off = world_with(TaskFamily::KnobCabinet, 2, Imperfections::none());
    let moved = (on.true_grasp_center() - off.true_grasp_center()).norm();
    assert!((moved - 0.003).abs() < 1e-9, "{moved}");
    assert_eq!(on.robot.reported(), off.robot.reported());
    let mut poses_on = Vec::new();
    let mut poses_off = Vec::new();
    on.robot.true_link_poses(&mut poses_on);
    off.robot.true_link_poses(&mut poses_off);
    let links = &on.robot.kinematics().links;
    let tip_moved = (poses_on[links.fingertip_left.0].translation.vector
        - poses_off[links.fingertip_left.0].translation.vector)
        .norm();
    assert!(
        (tip_moved - 0.003).abs() < 1e-9,
        "the drawn fingertip moved {tip_moved}"
    );
    let camera_moved = (poses_on[links.camera.0].translation.vector
        - poses_off[links.camera.0].translation.vector)
        .norm();
    assert_eq!(camera_moved, 0.0, "the camera stays where it is");
    // Push tool: 3 mm offset and 2° tilt move the tip by the offset plus the tilt's lever.
    let imp = Imperfections {
        push_tool_offset_m: [0.0, 0.003, 0.0],
        push_tool_tilt_rad: [0.0, 2f64.to_radians()],
        ..Imperfections::none()
    };
    let on = world_with(TaskFamily::LightButton, 2, imp);
    let off = world_with(TaskFamily::LightButton, 2, Imperfections::none());
    let moved = (on.true_push_tip() - off.true_push_tip()).norm();
    let lever = svm_sim::world::PUSH_TOOL_REACH_M * 2f64.to_radians().sin();
    assert!(
        (moved - (0.003 + lever)).abs() < 2e-4,
        "{moved} vs {}",
        0.003 + lever
    );
    // The camera extrinsic error moves the true camera, not the reported one.
    let imp = Imperfections {
        camera_translation_m: [0.003, 0.0, 0.0],
        ..Imperfections::none()
    };
    let on = world_with(TaskFamily::LightButton, 2, imp);
    let moved = (on.true_odom_from_camera().translation.vector
        - off.true_odom_from_camera().translation.vector)
        .norm();
    assert!((moved - 0.003).abs() < 1e-9, "{moved}");
    assert_eq!(
        on.robot.reported_odom_from_camera(),
        off.robot.reported_odom_from_camera()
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

/// Over many seeds (§5.2's starts, version 3): the start pose puts the target 25–50 cm ahead of the camera,
/// in view and at least 2 cm to the side (base travel), and the target is what the camera sees
/// at its pixel unless the fingers hide it.
#[test]
fn start_pose_shows_the_target() {
    let spec = v3_spec();
    let (k, g) = robot();
    for family in TaskFamily::ALL {
        let mut visible = 0;
        let seeds = 12;
        for seed in 0..seeds {
            let mut w = match World::new(&spec, family, seed, k.clone(), g.clone()) {
                Ok(w) => w,
                Err(e) => panic!("{family}/{seed}: {e}"),
            };
            let camera = w.robot.reported_odom_from_camera();
            let in_camera = camera.inverse() * w.scene.target.point;
            assert!(
                in_camera.z > 0.245 && in_camera.z < 0.505,
                "{family}/{seed}: {in_camera:?}"
            );
            assert!(
                in_camera.x.abs() > 0.0199 && in_camera.x.abs() < 0.1001,
                "{family}/{seed}: lateral {in_camera:?}"
            );
            let Some([u, v]) = w.target_pixel() else {
                panic!("{family}/{seed}: target behind the camera");
            };
            assert!(
                (10.0..630.0).contains(&u) && (10.0..470.0).contains(&v),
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
        // The fingertips may hide the target in some start poses, as on the robot.
        assert!(
            visible * 2 >= seeds,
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

fn grey_paint() -> Material {
    Material {
        kind: MaterialKind::Paint,
        base: [0.5, 0.5, 0.5],
        accent: [0.0; 3],
        frequency: 100.0,
        seed: 1,
    }
}

/// A scene of one grey box, seen by a camera at the odom origin looking along +z, with the
/// shipped depth model of an episode without bias.
fn render_box(center_z: f64, half: [f64; 3]) -> (Frame, SceneSpec) {
    let spec = spec();
    let depth = DepthModel {
        scale: 1.0,
        ..Imperfections::sample(&spec.imperfections, 0).depth
    };
    render_box_with(center_z, half, depth, grey_paint())
}

/// [`render_box`] with a given depth model and material.
fn render_box_with(
    center_z: f64,
    half: [f64; 3],
    depth: DepthModel,
    material: Material,
) -> (Frame, SceneSpec) {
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
    let mut frame = Frame::new(640, 480, spec.camera.depth_scale_m);
    let request = RenderRequest {
        intrinsics: camera_of(&spec.camera),
        camera: &spec.camera,
        depth,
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
    let i = &spec.imperfections;
    // Version 2: sigma = 0.5 mm + 0.012 / m · z², 4.8 mm at 0.6 m.
    let sigma = i.depth_noise_base_m + i.depth_noise_quadratic * 0.36;
    assert!((sigma - 0.00482).abs() < 1e-6);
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
    // The episode's scale bias shifts every depth by 1 %; metal and dark surfaces drop more.
    let ideal = DepthModel::ideal();
    let biased = DepthModel {
        scale: 1.01,
        ..ideal
    };
    let (frame, _) = render_box_with(0.61, [1.0, 1.0, 0.01], biased, grey_paint());
    let mut depths: Vec<f64> = frame
        .depth
        .iter()
        .filter(|&&d| d > 0)
        .map(|&d| d as f64 * cam.depth_scale_m)
        .collect();
    depths.sort_by(f64::total_cmp);
    let median = depths[depths.len() / 2];
    assert!((median - 0.606).abs() < 0.0002, "biased median {median}");
    let dropout = |material: Material| {
        let model = DepthModel {
            metal_dropout: 0.05,
            dark_dropout: 0.015,
            ..ideal
        };
        let (frame, _) = render_box_with(0.61, [1.0, 1.0, 0.01], model, material);
        frame.depth.iter().filter(|&&d| d == 0).count() as f64 / frame.depth.len() as f64
    };
    let metal = dropout(Material {
        kind: MaterialKind::Metal,
        ..grey_paint()
    });
    let dark = dropout(Material {
        base: [0.05, 0.05, 0.05],
        ..grey_paint()
    });
    let paint = dropout(grey_paint());
    assert!((metal - 0.05).abs() < 0.004, "metal {metal}");
    assert!((dark - 0.015).abs() < 0.002, "dark {dark}");
    assert!((paint - cam.depth_dropout).abs() < 0.002, "paint {paint}");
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

/// The robot's own grasp pose judged by each grasp family's rule: at the target with the
/// fingertips past it succeeds; beside it across the fingers, or short of it, fails (from a
/// §5.2 start, where the arm reaches the target with the fingers into the surface).
#[test]
fn grasps_are_judged_by_the_family_rule() {
    for family in [
        TaskFamily::KnobCabinet,
        TaskFamily::KnobDrawer,
        TaskFamily::HandleCabinet,
    ] {
        let mut w = world_from(&v3_spec(), family, 5, true);
        let k = w.robot.kinematics().clone();
        let region = w.scene.target.region;
        let needed = match w.scene.target.rule {
            svm_sim::scene::SuccessRule::Knob { tips_behind_m, .. } => tips_behind_m,
            svm_sim::scene::SuccessRule::Handle { bar_radius } => bar_radius,
            other => panic!("{family}: {other:?}"),
        };
        let reach = w.gripper().fingertip_reach_in_grasp.x;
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
                Ok(Ok(())) => (
                    w.judge_grasp(),
                    w.grasp_pose_for_true_joints(&w.robot.true_joints()),
                ),
                other => panic!("{family}: {other:?}"),
            }
        };
        // Depth along the normal: the fingers point into the surface, so the tips are `reach`
        // (times the pointing axis' share of the normal) behind the centre.
        let (_, pose) = judge_at(&mut w, region.center);
        let into = -pose.pointing.dot(&region.normal);
        assert!(
            into > 0.7,
            "{family}: the fingers point into the surface ({into})"
        );
        let depth_for_tips = |tips: f64| tips - reach * into;
        let inside = region.center - region.normal * depth_for_tips(needed + 0.003);
        let (j, _) = judge_at(&mut w, inside);
        assert!(j.success, "{family}: grasp at the target: {j:?}");
        let short = region.center - region.normal * depth_for_tips(needed - 0.003);
        let (j, _) = judge_at(&mut w, short);
        assert!(
            !j.success,
            "{family}: fingertips short of the target: {j:?}"
        );
        // Beside: across the fingers for a knob; along them, out of their sweep, for a bar.
        let across = region.normal.cross(&pose.closing).normalize();
        let beside = if family == TaskFamily::HandleCabinet {
            inside + pose.closing * 0.04
        } else {
            inside + across * 0.035
        };
        let (j, _) = judge_at(&mut w, beside);
        assert!(!j.success, "{family}: grasp beside the target: {j:?}");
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
/// A semantic task names a label only, and the detection nearest the image centre wins: at
/// the start no other object of the target's label is nearer the centre than the target.
#[test]
fn a_semantic_target_is_the_nearest_of_its_label_at_the_start() {
    let (k, _) = robot();
    let spec = spec();
    for family in TaskFamily::ALL.into_iter().filter(|f| f.semantic()) {
        for seed in 0..60 {
            let scene = Scene::generate(&spec, family, seed, &k).unwrap();
            assert!(
                scene.target_is_nearest_of_its_label(&spec, &k),
                "{family}/{seed}"
            );
        }
    }
}

/// The margin the evaluator reports for an ambiguous start: in the nominal start view the
/// target is at least as near the image centre as any other object of its label, and a camera
/// turned to look straight at a neighbour sees that neighbour nearer (a negative margin).
#[test]
fn the_label_margin_turns_negative_when_the_camera_looks_at_a_neighbour() {
    let (k, _) = robot();
    let spec = spec();
    let camera = camera_of(&spec.camera);
    let mut checked = 0;
    for seed in 0..40 {
        let scene = Scene::generate(&spec, TaskFamily::HandleCabinet, seed, &k).unwrap();
        let odom_from_camera = k.odom_from_link(&scene.start, k.links.camera);
        let Some(margin) = scene.label_margin_px(&odom_from_camera.inverse(), &camera) else {
            continue;
        };
        assert!(margin >= 0.0, "seed {seed}: nominal margin {margin}");
        let label = scene
            .objects
            .iter()
            .find(|o| o.id == scene.target.object)
            .unwrap()
            .label;
        let neighbour = scene
            .objects
            .iter()
            .find(|o| o.id != scene.target.object && o.label == label)
            .unwrap();
        let solids: Vec<_> = scene
            .solids
            .iter()
            .filter(|s| s.object == neighbour.id)
            .map(|s| s.odom_from_solid.translation.vector)
            .collect();
        let centre = Point3::from(solids.iter().sum::<Vector3<f64>>() / solids.len() as f64);
        // The same camera centre, its optical axis (+z) through the neighbour.
        let eye = odom_from_camera.translation.vector;
        let axis = (centre.coords - eye).normalize();
        let down = odom_from_camera.rotation * Vector3::y();
        let rotation = UnitQuaternion::face_towards(&axis, &down);
        let looking = Isometry3::from_parts(Translation3::from(eye), rotation);
        let turned = scene.label_margin_px(&looking.inverse(), &camera).unwrap();
        assert!(
            turned < 0.0,
            "seed {seed}: margin {turned} looking at the neighbour"
        );
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} scenes with two handles");
}

/// The starts derived from MOSART's navigation leg (the default, `config/scenes/default.toml`): a door's
/// camera stands toward its hinge by its stance's yaw (about 55 degrees for a left-hinged door,
/// 11 for a right-hinged one), both stances occur, and the target is in view and ahead.
#[test]
fn derived_starts_stand_each_door_toward_its_hinge() {
    let spec = spec();
    let (k, _) = robot();
    for family in [TaskFamily::KnobCabinet, TaskFamily::HandleCabinet] {
        let (mut left, mut right) = (0, 0);
        for seed in 0..16 {
            let scene = match Scene::generate(&spec, family, seed, &k) {
                Ok(s) => s,
                Err(e) => panic!("{family}/{seed}: {e}"),
            };
            let camera = k.odom_from_link(&scene.start, k.links.camera);
            let in_camera = camera.inverse() * scene.target.point;
            assert!(
                in_camera.z > 0.25 && in_camera.z < 0.75 && in_camera.x.abs() <= 0.2001,
                "{family}/{seed}: target at {in_camera:?} in the camera"
            );
            let flat = |v: Vector3<f64>| Vector3::new(v.x, v.y, 0.0).normalize();
            let normal = flat(scene.target.normal);
            let back = flat(-(camera.rotation * Vector3::z()));
            // Along the surface toward the hinge (the door's axis sits at its far edge).
            let toward_hinge = flat(scene.articulation.anchor - scene.target.point);
            let toward_hinge = flat(toward_hinge - normal * toward_hinge.dot(&normal));
            let yaw = back
                .dot(&toward_hinge)
                .atan2(back.dot(&normal))
                .to_degrees();
            // The hinge on the camera's left (as the room sees the door) is a left-hinged door.
            let camera_right = camera.rotation * Vector3::x();
            let hinge_on_left = toward_hinge.dot(&camera_right) < 0.0;
            if hinge_on_left {
                left += 1;
                assert!(
                    (34.5..=75.5).contains(&yaw),
                    "{family}/{seed}: left-hinged, yaw {yaw:.1}"
                );
            } else {
                right += 1;
                assert!(
                    (-9.5..=31.5).contains(&yaw),
                    "{family}/{seed}: right-hinged, yaw {yaw:.1}"
                );
            }
        }
        assert!(
            left > 0 && right > 0,
            "{family}: {left} left-hinged, {right} right-hinged"
        );
    }
}

/// MOSART hands over with the arm retracted and the wrist level, and the derived camera
/// distances are that camera's: a grasp family's start in `config/scenes/default.toml` keeps
/// the arm at 0 and the pitch at 0, and the target at the drawn distance, not pushed out by a
/// start extension; the push families keep the file's `[start] arm_m`.
#[test]
fn derived_grasp_starts_begin_with_the_arm_retracted_and_the_wrist_level() {
    let spec = spec();
    let (k, _) = robot();
    let families = [
        (TaskFamily::KnobCabinet, 0.30..=0.69),
        (TaskFamily::KnobDrawer, 0.41..=0.55),
        (TaskFamily::HandleCabinet, 0.30..=0.69),
    ];
    for (family, distances) in families {
        for seed in 0..12 {
            let scene = match Scene::generate(&spec, family, seed, &k) {
                Ok(s) => s,
                Err(e) => panic!("{family}/{seed}: {e}"),
            };
            assert_eq!(
                scene.start.arm, 0.0,
                "{family}/{seed}: the arm starts extended"
            );
            assert_eq!(
                scene.start.wrist_pitch, 0.0,
                "{family}/{seed}: the wrist starts pitched"
            );
            let camera = k.odom_from_link(&scene.start, k.links.camera);
            let ahead = (camera.inverse() * scene.target.point).z;
            assert!(
                distances.contains(&ahead),
                "{family}/{seed}: the target {ahead:.3} m ahead of the retracted camera"
            );
        }
    }
    let push = match Scene::generate(&spec, TaskFamily::LightButton, 3, &k) {
        Ok(s) => s,
        Err(e) => panic!("light-button/3: {e}"),
    };
    assert!(
        push.start.arm > 0.0 && push.start.arm <= spec.start.arm_m.1,
        "a push starts at {} m of arm",
        push.start.arm
    );
}
