//! The camera's motion between two frames from scene points tracked across the whole image,
//! with the previous frame's depth: a robust Gauss–Newton fit of a rigid motion to 3D–2D
//! correspondences. The scene is static, so a clicked target keeps its place in it; where
//! the target itself gives the tracker nothing to hold on to (a plain book spine, a plain
//! rocker paddle) or goes behind the gripper, its pixel follows this motion.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
pub use svm_camera_model::Pinhole;

/// Fit parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EgoParams {
    /// Gauss–Newton iterations per round.
    pub iterations: usize,
    /// Huber threshold of the reprojection residual (pixels).
    pub huber_px: f64,
    /// Correspondences with a final residual above this are outliers (pixels).
    pub inlier_px: f64,
    /// Fewer inliers than this: no estimate.
    pub min_inliers: usize,
}

impl Default for EgoParams {
    fn default() -> Self {
        Self {
            iterations: 12,
            huber_px: 1.0,
            inlier_px: 2.0,
            min_inliers: 12,
        }
    }
}

/// A motion estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EgoMotion {
    /// The camera's motion: a point in the previous camera frame mapped into the current one.
    pub current_from_previous: Isometry3<f64>,
    /// Correspondences that agree with it.
    pub inliers: usize,
    /// RMS reprojection residual of the inliers (pixels).
    pub rms_px: f64,
}

/// Fits `current_from_previous` to points `previous` (in the previous camera frame) seen at
/// pixels `observed` in the current frame. `None` when too few points agree.
pub fn estimate(
    previous: &[Point3<f64>],
    observed: &[[f64; 2]],
    camera: &Pinhole,
    params: &EgoParams,
) -> Option<EgoMotion> {
    let n = previous.len().min(observed.len());
    if n < params.min_inliers {
        return None;
    }
    let mut pose = Isometry3::identity();
    let mut use_point = vec![true; n];
    // Two rounds: fit with a robust loss, drop the outliers, fit again.
    for round in 0..2 {
        for _ in 0..params.iterations {
            let mut h = Matrix6::<f64>::zeros();
            let mut b = Vector6::<f64>::zeros();
            for i in (0..n).filter(|&i| use_point[i]) {
                let p = pose * previous[i];
                let Some(uv) = camera.project(&p) else {
                    continue;
                };
                let r = [observed[i][0] - uv[0], observed[i][1] - uv[1]];
                let norm = (r[0] * r[0] + r[1] * r[1]).sqrt();
                let w = if norm <= params.huber_px {
                    1.0
                } else {
                    params.huber_px / norm
                };
                let (x, y, z) = (p.x, p.y, p.z);
                // d(pixel)/d(point) times d(point)/d(ω, v) for a left perturbation
                // p ← p + ω × p + v.
                let du = [camera.fx / z, 0.0, -camera.fx * x / (z * z)];
                let dv = [0.0, camera.fy / z, -camera.fy * y / (z * z)];
                let row = |d: [f64; 3]| -> Vector6<f64> {
                    // ω × p = (ωy z − ωz y, ωz x − ωx z, ωx y − ωy x)
                    let dw = [
                        d[1] * (-z) + d[2] * y,
                        d[0] * z + d[2] * (-x),
                        d[0] * (-y) + d[1] * x,
                    ];
                    Vector6::new(dw[0], dw[1], dw[2], d[0], d[1], d[2])
                };
                let (ju, jv) = (row(du), row(dv));
                h += w * (ju * ju.transpose() + jv * jv.transpose());
                b += w * (ju * r[0] + jv * r[1]);
            }
            let delta = (h + Matrix6::identity() * 1e-9).lu().solve(&b)?;
            let rotation =
                UnitQuaternion::from_scaled_axis(Vector3::new(delta[0], delta[1], delta[2]));
            let step =
                Isometry3::from_parts(Translation3::new(delta[3], delta[4], delta[5]), rotation);
            pose = step * pose;
            if delta.norm() < 1e-7 {
                break;
            }
        }
        if round == 0 {
            for i in 0..n {
                use_point[i] = residual(&pose, &previous[i], observed[i], camera)
                    .is_some_and(|r| r <= params.inlier_px);
            }
        }
    }
    let residuals: Vec<f64> = (0..n)
        .filter_map(|i| residual(&pose, &previous[i], observed[i], camera))
        .filter(|&r| r <= params.inlier_px)
        .collect();
    if residuals.len() < params.min_inliers {
        return None;
    }
    let rms_px = (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt();
    Some(EgoMotion {
        current_from_previous: pose,
        inliers: residuals.len(),
        rms_px,
    })
}

fn residual(
    pose: &Isometry3<f64>,
    previous: &Point3<f64>,
    observed: [f64; 2],
    camera: &Pinhole,
) -> Option<f64> {
    let uv = camera.project(&(pose * previous))?;
    Some(((observed[0] - uv[0]).powi(2) + (observed[1] - uv[1]).powi(2)).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAMERA: Pinhole = Pinhole {
        width: 640,
        height: 480,
        fx: 383.0,
        fy: 383.0,
        cx: 320.0,
        cy: 240.0,
    };

    fn scene() -> Vec<Point3<f64>> {
        // A grid of points on two planes 0.3 m and 0.45 m away.
        let mut points = Vec::new();
        for i in 0..8 {
            for j in 0..6 {
                let z = if (i + j) % 2 == 0 { 0.3 } else { 0.45 };
                points.push(Point3::new(
                    -0.2 + 0.05 * i as f64,
                    -0.15 + 0.05 * j as f64,
                    z,
                ));
            }
        }
        points
    }

    #[test]
    fn a_known_motion_is_recovered_despite_outliers() {
        let truth = Isometry3::from_parts(
            Translation3::new(0.004, -0.006, -0.01),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005),
        );
        let previous = scene();
        let mut observed: Vec<[f64; 2]> = previous
            .iter()
            .filter_map(|p| CAMERA.project(&(truth * p)))
            .collect();
        // A fifth of the points are wrong by 10–20 px (points on the gripper, bad tracks).
        for (k, o) in observed.iter_mut().enumerate().filter(|(k, _)| k % 5 == 0) {
            o[0] += 10.0 + k as f64 * 0.2;
            o[1] -= 12.0;
        }
        let m = estimate(&previous, &observed, &CAMERA, &EgoParams::default()).expect("motion");
        let error = m.current_from_previous.inverse() * truth;
        assert!(error.translation.vector.norm() < 1e-4, "{error:?}");
        assert!(error.rotation.angle() < 1e-4, "{error:?}");
        assert_eq!(m.inliers, previous.len() - previous.len().div_ceil(5));
    }

    #[test]
    fn too_few_agreeing_points_give_no_estimate() {
        let previous: Vec<Point3<f64>> = scene().into_iter().take(10).collect();
        let observed: Vec<[f64; 2]> = previous.iter().filter_map(|p| CAMERA.project(p)).collect();
        assert!(estimate(&previous, &observed, &CAMERA, &EgoParams::default()).is_none());
    }
}
