//! The lifter: a 2D target and a depth image to a 3D point in the camera and odom frames.
//!
//! Depth is the median of the valid, unmasked pixels in a small window at (u, v). When the
//! pixel lies in the gripper mask or has no valid depth, the depth of the most recent prior
//! frame that saw the target is carried over by kinematics: that frame's 3D point (in odom)
//! is expressed in the current camera and its depth used along the current pixel's ray.

use nalgebra::{Isometry3, Point3};
use shm_types::{DepthSource, PixelTarget, PointTarget, TargetReason, TargetStatus};
use svm_camera_model::Pinhole;

pub mod node;

/// How the lifter reads depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LifterParams {
    /// The depth window is (2·half + 1)² pixels.
    pub half_window: usize,
    /// Nearest valid depth (m).
    pub depth_min_m: f64,
    /// Farthest valid depth (m).
    pub depth_max_m: f64,
}

impl Default for LifterParams {
    fn default() -> Self {
        Self {
            half_window: 3,
            depth_min_m: 0.07,
            depth_max_m: 1.0,
        }
    }
}

/// The depth image of one frame, as the lifter reads it.
pub struct DepthView<'a> {
    /// Depth, row-major, `camera.width` per row (0 = none).
    pub depth: &'a [u16],
    /// The gripper mask (non-zero = masked).
    pub mask: &'a [u8],
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// The frame's camera.
    pub camera: Pinhole,
    /// The masked pixels' depth was painted from earlier frames (not the gripper's own).
    pub inpainted: bool,
}

/// Lifts targets, remembering the last point that had its own depth.
#[derive(Default)]
pub struct Lifter {
    /// How depth is read.
    pub params: LifterParams,
    last_seen: Option<Point3<f64>>,
}

impl Lifter {
    /// A lifter with no prior target.
    pub fn new(params: LifterParams) -> Self {
        Self {
            params,
            last_seen: None,
        }
    }

    /// Forgets the prior target (a new goal).
    pub fn reset(&mut self) {
        self.last_seen = None;
    }

    /// Median depth (m) of valid, unmasked pixels in the window, if any.
    pub fn window_depth(&self, view: &DepthView<'_>, u: usize, v: usize) -> Option<f64> {
        self.window_depth_where(view, u, v, |i| view.mask[i] == 0)
    }

    /// Median depth (m) of the valid pixels in the window for which `use_pixel` holds.
    fn window_depth_where(
        &self,
        view: &DepthView<'_>,
        u: usize,
        v: usize,
        use_pixel: impl Fn(usize) -> bool,
    ) -> Option<f64> {
        let hw = self.params.half_window as isize;
        let mut values = Vec::with_capacity(((2 * hw + 1) * (2 * hw + 1)) as usize);
        for dy in -hw..=hw {
            for dx in -hw..=hw {
                let (x, y) = (u as isize + dx, v as isize + dy);
                if x < 0
                    || y < 0
                    || x >= (view.camera.width as usize) as isize
                    || y >= (view.camera.height as usize) as isize
                {
                    continue;
                }
                let i = y as usize * (view.camera.width as usize) + x as usize;
                if !use_pixel(i) || view.depth[i] == 0 {
                    continue;
                }
                let z = view.depth[i] as f64 * view.depth_scale_m;
                if z >= self.params.depth_min_m && z <= self.params.depth_max_m {
                    values.push(z);
                }
            }
        }
        if values.is_empty() {
            return None;
        }
        values.sort_by(|a, b| a.total_cmp(b));
        Some(values[values.len() / 2])
    }

    /// Lifts `pixel` with the frame's depth and camera pose (`None`: no pose at capture time).
    pub fn lift(
        &mut self,
        pixel: &PixelTarget,
        view: &DepthView<'_>,
        odom_from_camera: Option<&Isometry3<f64>>,
    ) -> PointTarget {
        let mut out = PointTarget {
            frame_sequence: pixel.frame_sequence,
            capture_ns: pixel.capture_ns,
            goal_id: pixel.goal_id,
            trace: pixel.trace,
            status: TargetStatus::Invalid.code(),
            ..PointTarget::default()
        };
        let occluded = TargetStatus::try_from(pixel.status) == Ok(TargetStatus::Occluded);
        if occluded && pixel.inliers == 0 {
            // The tracker could not move the target behind the gripper: no point to give.
            out.status = TargetStatus::Occluded.code();
            out.reason = TargetReason::OccludedUntracked.code();
            return out;
        }
        if !occluded && TargetStatus::try_from(pixel.status) != Ok(TargetStatus::Valid) {
            out.status = if pixel.status == TargetStatus::Lost.code() {
                TargetStatus::Lost.code()
            } else {
                TargetStatus::Invalid.code()
            };
            out.reason = TargetReason::PixelNotValid.code();
            return out;
        }
        let (u, v) = (pixel.u, pixel.v);
        if !(u.is_finite() && v.is_finite())
            || u < 0.0
            || v < 0.0
            || u > ((view.camera.width as usize) - 1) as f64
            || v > ((view.camera.height as usize) - 1) as f64
        {
            out.reason = TargetReason::OffImage.code();
            return out;
        }
        let Some(odom_from_camera) = odom_from_camera else {
            out.reason = TargetReason::NoPose.code();
            return out;
        };
        let (ui, vi) = (u.round() as usize, v.round() as usize);
        let masked = occluded || view.mask[vi * (view.camera.width as usize) + ui] > 0;
        let ray = |z: f64| view.camera.backproject([u, v], z);
        let own = if masked {
            None
        } else {
            self.window_depth(view, ui, vi)
        };
        let (point, source) = match own {
            Some(z) => {
                let p = ray(z);
                self.last_seen = Some(odom_from_camera * p);
                (p, DepthSource::Current)
            }
            None => {
                let prior = self.last_seen.map(|q| odom_from_camera.inverse() * q);
                match prior {
                    Some(q) if q.z >= self.params.depth_min_m && q.z <= self.params.depth_max_m => {
                        (ray(q.z), DepthSource::PriorFrame)
                    }
                    _ => match self.window_depth_where(view, ui, vi, |_| view.inpainted) {
                        Some(z) if masked => {
                            let p = ray(z);
                            self.last_seen = Some(odom_from_camera * p);
                            (p, DepthSource::Inpainted)
                        }
                        _ => {
                            out.reason = TargetReason::NoDepth.code();
                            return out;
                        }
                    },
                }
            }
        };
        let odom = odom_from_camera * point;
        out.point_camera = point.coords.into();
        out.point_odom = odom.coords.into();
        out.depth_source = source as u32;
        // An occluded pixel still gives a point (its depth from a prior frame); the status
        // tells the servo it was not seen directly.
        out.status = if occluded {
            TargetStatus::Occluded.code()
        } else {
            TargetStatus::Valid.code()
        };
        out.reason = TargetReason::None.code();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    const W: usize = 64;
    const H: usize = 48;

    fn camera() -> Pinhole {
        Pinhole {
            width: W as u32,
            height: H as u32,
            fx: 50.0,
            fy: 50.0,
            cx: 32.0,
            cy: 24.0,
        }
    }

    fn pixel(u: f64, v: f64) -> PixelTarget {
        PixelTarget {
            u,
            v,
            status: TargetStatus::Valid.code(),
            frame_sequence: 1,
            ..PixelTarget::default()
        }
    }

    #[test]
    fn lifts_with_the_window_median() {
        let mut depth = vec![5000u16; W * H]; // 0.5 m
        depth[24 * W + 32] = 9000; // one outlier in the window
        depth[25 * W + 32] = 0; // one hole
        let mask = vec![0u8; W * H];
        let view = DepthView {
            depth: &depth,
            mask: &mask,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: false,
        };
        let pose =
            Isometry3::from_parts(Translation3::new(1.0, 0.0, 0.0), UnitQuaternion::identity());
        let t = Lifter::default().lift(&pixel(42.0, 24.0), &view, Some(&pose));
        assert_eq!(t.status, TargetStatus::Valid.code());
        assert_eq!(t.depth_source, DepthSource::Current.code());
        assert!((t.point_camera[2] - 0.5).abs() < 1e-9);
        assert!(
            (t.point_camera[0] - 0.1).abs() < 1e-9,
            "(42 - 32) / 50 * 0.5"
        );
        assert!((t.point_odom[0] - 1.1).abs() < 1e-9);
    }

    #[test]
    fn masked_pixels_take_the_prior_frames_depth_through_kinematics() {
        let mut lifter = Lifter::default();
        let depth = vec![4000u16; W * H]; // 0.4 m
        let clear = vec![0u8; W * H];
        let first = DepthView {
            depth: &depth,
            mask: &clear,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: false,
        };
        let pose0 = Isometry3::identity();
        let seen = lifter.lift(&pixel(32.0, 24.0), &first, Some(&pose0));
        assert_eq!(seen.depth_source, DepthSource::Current.code());
        // The camera moved 10 cm towards the target, and the gripper now covers it.
        let masked = vec![255u8; W * H];
        let zeros = vec![0u16; W * H];
        let second = DepthView {
            depth: &zeros,
            mask: &masked,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: false,
        };
        let pose1 =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
        let t = lifter.lift(&pixel(32.0, 24.0), &second, Some(&pose1));
        assert_eq!(t.status, TargetStatus::Valid.code());
        assert_eq!(t.depth_source, DepthSource::PriorFrame.code());
        assert!(
            (t.point_camera[2] - 0.3).abs() < 1e-9,
            "{:?}",
            t.point_camera
        );
        assert!((t.point_odom[2] - 0.4).abs() < 1e-9);
    }

    #[test]
    fn a_fresh_lifter_takes_the_inpainted_depth_behind_the_gripper() {
        // A restarted lifter has no prior point; the target is behind the gripper.
        let painted = vec![4200u16; W * H]; // 0.42 m, painted from earlier frames
        let masked = vec![255u8; W * H];
        let mut view = DepthView {
            depth: &painted,
            mask: &masked,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: true,
        };
        let pose = Isometry3::identity();
        let occluded = PixelTarget {
            status: TargetStatus::Occluded.code(),
            inliers: 5,
            ..pixel(32.0, 24.0)
        };
        let t = Lifter::default().lift(&occluded, &view, Some(&pose));
        assert_eq!(t.depth_source, DepthSource::Inpainted.code(), "{t:?}");
        assert!((t.point_camera[2] - 0.42).abs() < 1e-9);
        // Passed through, the masked depth is the gripper's own: no point.
        view.inpainted = false;
        let t = Lifter::default().lift(&occluded, &view, Some(&pose));
        assert_eq!(t.reason, TargetReason::NoDepth.code(), "{t:?}");
    }

    #[test]
    fn invalid_inputs_are_marked_with_a_reason() {
        let mut lifter = Lifter::default();
        let depth = vec![0u16; W * H];
        let mask = vec![0u8; W * H];
        let view = DepthView {
            depth: &depth,
            mask: &mask,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: false,
        };
        let pose = Isometry3::identity();
        let t = lifter.lift(&pixel(10.0, 10.0), &view, Some(&pose));
        assert_eq!(
            (t.status, t.reason),
            (TargetStatus::Invalid.code(), TargetReason::NoDepth.code())
        );
        let t = lifter.lift(&pixel(-3.0, 10.0), &view, Some(&pose));
        assert_eq!(t.reason, TargetReason::OffImage.code());
        let mut lost = pixel(10.0, 10.0);
        lost.status = TargetStatus::Lost.code();
        let t = lifter.lift(&lost, &view, Some(&pose));
        assert_eq!(
            (t.status, t.reason),
            (
                TargetStatus::Lost.code(),
                TargetReason::PixelNotValid.code()
            )
        );
        let far = vec![15000u16; W * H]; // 1.5 m: out of range
        let view = DepthView {
            depth: &far,
            ..view
        };
        assert_eq!(
            lifter.lift(&pixel(10.0, 10.0), &view, Some(&pose)).reason,
            TargetReason::NoDepth.code()
        );
        assert_eq!(
            lifter.lift(&pixel(10.0, 10.0), &view, None).reason,
            TargetReason::NoPose.code()
        );
    }
}
