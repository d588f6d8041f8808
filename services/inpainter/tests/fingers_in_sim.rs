//! The finger fit on frames the simulator renders with the v2 imperfections: the correction
//! it measures must put the tool where the world really has it, from the reported joints
//! and the raw depth alone.

use nalgebra::Point3;
use svm_inpainter::fingers::{fit_fingers, FingerModel, FitParams};
use svm_sim::{Frame, SceneSpec, TaskFamily, World};

/// The world of `family`/`seed` and the wrist camera's first frame of it.
fn rendered(
    spec: &SceneSpec,
    kinematics: &std::sync::Arc<svm_kinematics::StretchKinematics>,
    gripper: &std::sync::Arc<svm_sim::GripperModel>,
    family: TaskFamily,
    seed: u64,
) -> (World, Frame) {
    let mut world = match World::new(spec, family, seed, kinematics.clone(), gripper.clone()) {
        Ok(world) => world,
        Err(e) => panic!("{family:?}/{seed}: {e}"),
    };
    let mut frame = Frame::new(
        spec.camera.width,
        spec.camera.height,
        spec.camera.depth_scale_m,
    );
    world.render(&mut frame);
    (world, frame)
}

#[test]
fn the_fit_puts_the_grasp_centre_where_the_world_has_it() {
    let spec = SceneSpec::default_spec().expect("shipped scene spec");
    let (kinematics, gripper) = svm_sim::shipped_robot().expect("shipped robot");
    let model = FingerModel::load(&kinematics, 0.0015).expect("finger meshes");
    let k = &kinematics;
    let mut worst_nominal = 0.0f64;
    let mut fitted = 0;
    for (family, seed) in [
        (TaskFamily::LightButton, 9900),
        (TaskFamily::ToggleSwitch, 9901),
        (TaskFamily::KnobCabinet, 9902),
        (TaskFamily::HandleCabinet, 9903),
    ] {
        let (world, frame) = rendered(&spec, &kinematics, &gripper, family, seed);
        let joints = world.robot.reported();
        let nominal = model.in_camera(k, &joints);
        let started = std::time::Instant::now();
        let fit = match fit_fingers(
            &nominal,
            &frame.depth,
            frame.depth_scale_m,
            &world.intrinsics,
            &FitParams::default(),
        ) {
            Ok(fit) => fit,
            Err(e) => panic!("{family:?}/{seed}: {e}"),
        };
        eprintln!("fit in {:.1} ms", started.elapsed().as_secs_f64() * 1e3);
        fitted += 1;
        // The grasp centre: nominal (URDF, reported joints) and true, in the true camera.
        let camera_from_odom = k.odom_from_link(&joints, k.links.camera).inverse();
        let nominal_grasp =
            camera_from_odom * k.odom_from_link(&joints, k.links.grasp_center) * Point3::origin();
        let mut poses = Vec::new();
        world.robot.true_link_poses(&mut poses);
        let true_grasp = world.true_odom_from_camera().inverse()
            * poses[k.links.grasp_center.0]
            * Point3::origin();
        // The depth camera sees everything scaled by its bias, the target as much as the tool.
        let seen_grasp = true_grasp * world.robot.imperfections().depth.scale;
        let before = (seen_grasp - nominal_grasp).norm();
        let fitted_grasp = fit.observed_from_nominal * nominal_grasp;
        let after = (seen_grasp - fitted_grasp).norm();
        eprintln!(
            "{family:?}/{seed}: URDF {:.2} mm off, fitted {:.2} mm off (RMS {:.2} mm, {} of {} points)",
            1e3 * before,
            1e3 * after,
            1e3 * fit.residual_m,
            fit.inliers,
            fit.observed
        );
        worst_nominal = worst_nominal.max(before);
        assert!(
            after < 0.0015,
            "{family:?}/{seed}: {:.2} mm off after the fit",
            1e3 * after
        );
    }
    assert_eq!(fitted, 4);
    assert!(
        worst_nominal > 0.003,
        "the imperfections moved the tool ({:.2} mm)",
        1e3 * worst_nominal
    );
}

#[test]
fn the_rod_fit_puts_the_push_tip_where_the_world_has_it() {
    use svm_inpainter::fingers::{fit_push_tool, PushToolModel, RodFitParams, RodShape};
    let spec = SceneSpec::default_spec().expect("shipped scene spec");
    let (kinematics, gripper) = svm_sim::shipped_robot().expect("shipped robot");
    let fingers = FingerModel::load(&kinematics, 0.0015).expect("finger meshes");
    let rod = PushToolModel::rod(&kinematics, RodShape::SHIPPED, 0.001);
    let k = &kinematics;
    let mut worst_fingers_only = 0.0f64;
    let mut fitted = 0;
    // Seeds whose push tool sits low in the fingers hide its rod behind the fingertips (9603,
    // 9604): the fit must refuse them, not fit the fingertips.
    for (family, seed) in [
        (TaskFamily::LightButton, 9602),
        (TaskFamily::LightButton, 9603),
        (TaskFamily::ToggleSwitch, 9901),
        (TaskFamily::BookPush, 9904),
        (TaskFamily::LightButton, 9600),
        (TaskFamily::LightButton, 9604),
        (TaskFamily::ToggleSwitch, 9602),
        (TaskFamily::ToggleSwitch, 9607),
        (TaskFamily::BookPush, 9600),
    ] {
        let (world, frame) = rendered(&spec, &kinematics, &gripper, family, seed);
        let joints = world.robot.reported();
        let nominal_fingers = fingers.in_camera(k, &joints);
        let finger_fit = match fit_fingers(
            &nominal_fingers,
            &frame.depth,
            frame.depth_scale_m,
            &world.intrinsics,
            &FitParams::default(),
        ) {
            Ok(fit) => fit,
            Err(e) => panic!("{family:?}/{seed}: fingers: {e}"),
        };
        let prior = finger_fit.observed_from_nominal;
        let started = std::time::Instant::now();
        let fit = match fit_push_tool(
            &rod.in_camera(k, &joints),
            &svm_inpainter::fingers::moved(&nominal_fingers, &prior),
            &prior,
            &frame.depth,
            frame.depth_scale_m,
            &world.intrinsics,
            &RodFitParams::default(),
        ) {
            Ok(fit) => fit,
            Err(e) => {
                eprintln!("{family:?}/{seed}: rod: {e}");
                continue;
            }
        };
        fitted += 1;
        eprintln!("rod fit in {:.1} ms", started.elapsed().as_secs_f64() * 1e3);
        // The tip, nominal and true, in the camera; the true one as the depth camera sees it.
        let camera_from_odom = k.odom_from_link(&joints, k.links.camera).inverse();
        let nominal_tip = camera_from_odom
            * k.odom_from_link(&joints, k.links.grasp_center)
            * gripper.push_tip_in_grasp;
        let true_tip = world.true_odom_from_camera().inverse()
            * world.push_tip_for_true_joints(&world.robot.true_joints());
        let seen_tip = true_tip * world.robot.imperfections().depth.scale;
        // Only the error across the rod counts: along it, a push just touches sooner.
        let axis = (fit.observed_from_nominal.rotation
            * (camera_from_odom.rotation
                * k.odom_from_link(&joints, k.links.grasp_center).rotation
                * nalgebra::Vector3::x()))
        .normalize();
        let across = |p: Point3<f64>| {
            let d = seen_tip - p;
            (d - axis * d.dot(&axis)).norm()
        };
        let fingers_only = across(prior * nominal_tip);
        let after = across(fit.observed_from_nominal * nominal_tip);
        eprintln!(
            "{family:?}/{seed}: push tip across the rod: URDF {:.2} mm, fingers' fit {:.2} mm, rod fit {:.2} mm (RMS {:.2} mm, {} of {} points)",
            1e3 * across(nominal_tip),
            1e3 * fingers_only,
            1e3 * after,
            1e3 * fit.residual_m,
            fit.inliers,
            fit.observed
        );
        worst_fingers_only = worst_fingers_only.max(fingers_only);
        assert!(
            after < 0.0015,
            "{family:?}/{seed}: the tip {:.2} mm off after the rod fit",
            1e3 * after
        );
    }
    assert!(fitted >= 5, "{fitted} of 9 rods fitted");
    assert!(
        worst_fingers_only > 0.004,
        "the push tool's own error moved the tip ({:.2} mm)",
        1e3 * worst_fingers_only
    );
}
