//! The finger fit on frames the simulator renders with the v2 imperfections: the correction
//! it measures must put the tool where the world really has it, from the reported joints
//! and the raw depth alone.

use nalgebra::Point3;
use svm_inpainter::fingers::{fit_fingers, FingerModel, FitParams};
use svm_sim::{Frame, SceneSpec, TaskFamily, World};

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
        let mut world =
            World::new(&spec, family, seed, kinematics.clone(), gripper.clone()).expect("a world");
        let mut frame = Frame::new(
            spec.camera.width,
            spec.camera.height,
            spec.camera.depth_scale_m,
        );
        world.render(&mut frame);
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
