//! The lifter: a 2D target and a depth image to a 3D point in the camera and odom frames.
//!
//! A detection (a pixel target with a box) is lifted at the front surface of what the box
//! holds: the valid, unmasked pixels of the box that stand furthest off the surface around the
//! box (a plane fitted to a ring of pixels around it), within a thin band, and their centroid. A box's centre
//! is not the target's: a knob seen from above fills its box with its face *and* its top, and
//! the centre pixel lands on the top, ~7 mm above the face centre the grasp must reach. The
//! same front points give the target's long axis when they are elongated (a handle bar), for
//! the grasp to close across it.
//!
//! A tracked point (no box) takes the median depth of the valid, unmasked pixels in a small
//! window at (u, v). When the pixel lies in the gripper mask or has no valid depth, the depth
//! of the most recent prior frame that saw the target is carried over by kinematics: that
//! frame's 3D point (in odom) is expressed in the current camera and its depth used along the
//! current pixel's ray.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use shm_types::{DepthSource, PixelSource, PixelTarget, PointTarget, TargetReason, TargetStatus};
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
    /// A box's front surface: its pixels within this distance (m) of the ones standing furthest
    /// off the surface the target is mounted on. Thinner than any target's protrusion from its surface (knobs
    /// 18 mm, handles 25 mm), thicker than the depth noise at arm's length (≈ 1–2 mm).
    pub front_band_m: f64,
    /// Fewest front pixels for a box to be lifted at its front surface (else at its centre).
    pub front_min_points: usize,
    /// The front surface has a long axis when its spread along it is at least this many
    /// times its spread across (a bar of 8–22 cm and 1–2 cm: 4–20; a knob's face: ≈ 1).
    pub axis_min_elongation: f64,
}

impl Default for LifterParams {
    fn default() -> Self {
        Self {
            half_window: 3,
            depth_min_m: 0.07,
            depth_max_m: 1.0,
            front_band_m: 0.006,
            front_min_points: 12,
            axis_min_elongation: 2.5,
        }
    }
}

/// What a box's front surface gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontSurface {
    /// The centroid of the front pixels, camera frame (m).
    pub point_camera: Point3<f64>,
    /// Their long axis in odom (unit), when elongated.
    pub axis_odom: Option<Vector3<f64>>,
    /// The normal of the surface the target is mounted on, out of it, in odom (`None`: no
    /// plane was fitted around the box).
    pub normal_odom: Option<Vector3<f64>>,
    /// The box's width and height at the centroid's depth (m).
    pub size_m: [f64; 2],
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

    /// The camera-frame point of pixel (x, y), when it has valid, unmasked depth.
    fn pixel_point(&self, view: &DepthView<'_>, x: usize, y: usize) -> Option<Point3<f64>> {
        let i = y * view.camera.width as usize + x;
        if view.mask[i] != 0 || view.depth[i] == 0 {
            return None;
        }
        let z = view.depth[i] as f64 * view.depth_scale_m;
        (z >= self.params.depth_min_m && z <= self.params.depth_max_m)
            .then(|| view.camera.backproject([x as f64, y as f64], z))
    }

    /// The surface the target is mounted on, from the pixels in a ring around its box: a
    /// least-squares plane, refitted once without the points more than 5 mm off the first
    /// fit (a neighbour's edge, a gap). Returns a point on it and its normal towards the
    /// camera; `None` when the ring has too few points or they do not make a plane.
    fn mounting_plane(
        &self,
        view: &DepthView<'_>,
        [x0, y0, x1, y1]: [usize; 4],
    ) -> Option<(Point3<f64>, Vector3<f64>)> {
        let (w, h) = (view.camera.width as usize, view.camera.height as usize);
        let margin = ((x1 - x0).max(y1 - y0) / 3).clamp(4, 40);
        let (rx0, ry0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
        let (rx1, ry1) = ((x1 + margin).min(w - 1), (y1 + margin).min(h - 1));
        // Every other pixel of the ring is plenty for a plane.
        let mut ring = Vec::new();
        for y in (ry0..=ry1).step_by(2) {
            for x in (rx0..=rx1).step_by(2) {
                let inside = (x0..=x1).contains(&x) && (y0..=y1).contains(&y);
                if !inside {
                    ring.extend(self.pixel_point(view, x, y));
                }
            }
        }
        let fit = |points: &[Point3<f64>]| -> Option<(Point3<f64>, Vector3<f64>)> {
            if points.len() < self.params.front_min_points {
                return None;
            }
            let (c, cov) = centroid_and_covariance(points);
            let eigen = cov.symmetric_eigen();
            let (k, _) = eigen
                .eigenvalues
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))?;
            let mut normal: Vector3<f64> = eigen.eigenvectors.column(k).into_owned();
            // Towards the camera (at the origin).
            if normal.dot(&c.coords) > 0.0 {
                normal = -normal;
            }
            Some((c, normal))
        };
        let (c, normal) = fit(&ring)?;
        ring.retain(|p| (p - c).dot(&normal).abs() < 0.005);
        let (c, normal) = fit(&ring)?;
        // A surface seen nearly edge-on gives no usable standoff.
        (normal.dot(&-c.coords.normalize()) > 0.3).then_some((c, normal))
    }

    /// The front surface of the box `bbox` (x0, y0, x1, y1 in pixels): the valid, unmasked
    /// pixels that stand furthest off the surface the target is mounted on (a plane fitted
    /// around the box), within [`LifterParams::front_band_m`] of the furthest ones (the 95th
    /// percentile, so that a few noisy pixels do not set it). Standoff from that surface,
    /// not depth, orders them: a knob face or a bar seen obliquely (the surface turned 15°,
    /// the target 10 cm off the optical axis) spans centimetres of depth but none of standoff.
    /// Without a plane the depth along the camera's levelled view of the box orders them.
    /// `None` with fewer than [`LifterParams::front_min_points`].
    pub fn front_surface(
        &self,
        view: &DepthView<'_>,
        bbox: [f32; 4],
        odom_from_camera: &Isometry3<f64>,
    ) -> Option<FrontSurface> {
        let (w, h) = (view.camera.width as usize, view.camera.height as usize);
        let clamp = |x: f32, n: usize| (x.max(0.0) as usize).min(n.saturating_sub(1));
        let (x0, y0) = (clamp(bbox[0], w), clamp(bbox[1], h));
        let (x1, y1) = (clamp(bbox[2], w), clamp(bbox[3], h));
        if x1 <= x0 || y1 <= y0 {
            return None;
        }
        // "Out of the surface": its normal, or else towards the camera along the level view.
        let plane = self.mounting_plane(view, [x0, y0, x1, y1]);
        let normal_odom = plane.map(|(_, normal)| odom_from_camera.rotation * normal);
        let outward = match plane {
            Some((_, normal)) => normal,
            None => {
                let centre = [0.5 * (x0 + x1) as f64, 0.5 * (y0 + y1) as f64];
                let ray = odom_from_camera.rotation * view.camera.backproject(centre, 1.0).coords;
                let level = Vector3::new(ray.x, ray.y, 0.0).try_normalize(1e-9)?;
                -(odom_from_camera.rotation.inverse() * level)
            }
        };
        let mut points = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                if let Some(p) = self.pixel_point(view, x, y) {
                    points.push((outward.dot(&p.coords), p));
                }
            }
        }
        if points.len() < self.params.front_min_points {
            return None;
        }
        let mut standoff: Vec<f64> = points.iter().map(|(s, _)| *s).collect();
        let k = standoff.len() / 20;
        let (_, furthest, _) = standoff.select_nth_unstable_by(k, |a, b| b.total_cmp(a));
        let front = *furthest - self.params.front_band_m;
        let kept: Vec<Point3<f64>> = points
            .iter()
            .filter(|(s, _)| *s >= front)
            .map(|(_, p)| *p)
            .collect();
        if kept.len() < self.params.front_min_points {
            return None;
        }
        let (centroid, covariance) = centroid_and_covariance(&kept);
        // Spread across the outward direction: the covariance in the plane facing it.
        let flatten = Matrix3::identity() - outward * outward.transpose();
        let eigen = (flatten * covariance * flatten).symmetric_eigen();
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let (major, minor) = (
            eigen.eigenvalues[order[0]].max(0.0),
            eigen.eigenvalues[order[1]].max(0.0),
        );
        let elongated =
            major > 0.0 && major >= self.params.axis_min_elongation.powi(2) * minor.max(1e-12);
        let axis_odom = elongated
            .then(|| {
                (odom_from_camera.rotation * eigen.eigenvectors.column(order[0]).into_owned())
                    .try_normalize(1e-9)
            })
            .flatten();
        let z = centroid.z;
        Some(FrontSurface {
            point_camera: centroid,
            axis_odom,
            normal_odom,
            size_m: [
                (x1 - x0) as f64 * z / view.camera.fx,
                (y1 - y0) as f64 * z / view.camera.fy,
            ],
        })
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
        let boxed = pixel.source == PixelSource::Detector.code() && !occluded;
        let front = if boxed {
            self.front_surface(view, pixel.bbox, odom_from_camera)
        } else {
            None
        };
        let own = if masked || front.is_some() {
            None
        } else {
            self.window_depth(view, ui, vi)
        };
        let (point, source) = match (front, own) {
            (Some(front), _) => {
                if let Some(axis) = front.axis_odom {
                    out.axis_odom = axis.into();
                }
                if let Some(normal) = front.normal_odom {
                    out.normal_odom = normal.into();
                }
                out.size_m = front.size_m;
                self.last_seen = Some(odom_from_camera * front.point_camera);
                (front.point_camera, DepthSource::Current)
            }
            (None, Some(z)) => {
                let p = ray(z);
                self.last_seen = Some(odom_from_camera * p);
                (p, DepthSource::Current)
            }
            (None, None) => {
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

/// The centroid of `points` (non-empty) and their covariance about it.
fn centroid_and_covariance(points: &[Point3<f64>]) -> (Point3<f64>, Matrix3<f64>) {
    let n = points.len() as f64;
    let centroid = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
    let covariance = points
        .iter()
        .map(|p| (p - centroid) * (p - centroid).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    (centroid, covariance)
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

    /// A camera looking along odom x, level (optical z → x, x → −y, y → −z).
    fn level_camera() -> Isometry3<f64> {
        let rotation = nalgebra::Rotation3::from_basis_unchecked(&[
            -Vector3::y(),
            -Vector3::z(),
            Vector3::x(),
        ]);
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_rotation_matrix(&rotation),
        )
    }

    fn detection(bbox: [f32; 4]) -> PixelTarget {
        PixelTarget {
            source: PixelSource::Detector.code(),
            bbox,
            ..pixel(
                0.5 * (bbox[0] + bbox[2]) as f64,
                0.5 * (bbox[1] + bbox[3]) as f64,
            )
        }
    }

    #[test]
    fn a_detection_is_lifted_at_its_front_face_not_its_box_centre() {
        // A knob seen from above: its face (rows 26–33, 0.300 m) under its top (rows 16–25,
        // 0.308–0.326 m, receding; a row is 6 mm here), the door behind at 0.330 m; the box
        // holds face and top.
        let mut depth = vec![3300u16; W * H];
        for y in 16..=33 {
            for x in 28..=36 {
                depth[y * W + x] = if y >= 26 {
                    3000
                } else {
                    3080 + 20 * (25 - y) as u16
                };
            }
        }
        let mask = vec![0u8; W * H];
        let view = DepthView {
            depth: &depth,
            mask: &mask,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: false,
        };
        let pose = level_camera();
        let bbox = [27.0, 15.0, 37.0, 34.0];
        let t = Lifter::default().lift(&detection(bbox), &view, Some(&pose));
        assert_eq!(t.status, TargetStatus::Valid.code());
        // The face's centre: row 29.5, column 32, 0.300 m.
        let want = camera().backproject([32.0, 29.5], 0.3);
        let got = Point3::from(t.point_camera);
        assert!((got - want).norm() < 1.5e-3, "{got} against {want}");
        // The box centre (row 24.5) lies on the top, 5 px higher: the old lift was that far off.
        let centre = camera().backproject([32.0, 24.5], 0.3);
        assert!((centre - want).norm() > 0.025);
        assert_eq!(t.axis_odom, [0.0; 3], "a round face has no long axis");
        // The box, 10 × 19 px, at 0.3 m and 50 px/m·m: 60 × 114 mm.
        assert!((t.size_m[0] - 0.06).abs() < 1e-3 && (t.size_m[1] - 0.114).abs() < 1e-3);
    }

    #[test]
    fn an_elongated_front_gives_the_long_axis_in_odom() {
        // A horizontal bar (rows 22–25, columns 12–52, 0.30 m) on posts behind it.
        let mut depth = vec![3400u16; W * H];
        for y in 22..=25 {
            for x in 12..=52 {
                depth[y * W + x] = 3000;
            }
        }
        for y in 26..=30 {
            for x in [14, 15, 49, 50] {
                depth[y * W + x] = 3200;
            }
        }
        let mask = vec![0u8; W * H];
        let view = DepthView {
            depth: &depth,
            mask: &mask,
            depth_scale_m: 1e-4,
            camera: camera(),
            inpainted: false,
        };
        let pose = level_camera();
        let t = Lifter::default().lift(&detection([10.0, 20.0, 54.0, 31.0]), &view, Some(&pose));
        let axis = Vector3::from(t.axis_odom);
        // Camera x is odom −y: the bar runs along odom y.
        assert!(axis.y.abs() > 0.99, "{axis}");
        // A vertical bar: the axis is odom z.
        let mut depth = vec![3400u16; W * H];
        for y in 4..=44 {
            for x in 30..=33 {
                depth[y * W + x] = 3000;
            }
        }
        let view = DepthView {
            depth: &depth,
            ..view
        };
        let t = Lifter::default().lift(&detection([28.0, 2.0, 35.0, 46.0]), &view, Some(&pose));
        assert!(
            Vector3::from(t.axis_odom).z.abs() > 0.99,
            "{:?}",
            t.axis_odom
        );
        // A tracked point (no box) is lifted at its pixel, with no axis.
        let t = Lifter::default().lift(&pixel(31.0, 20.0), &view, Some(&pose));
        assert_eq!(t.axis_odom, [0.0; 3]);
        assert!((t.point_camera[2] - 0.3).abs() < 1e-9);
        // A bar 2.6 cm in front of a door turned 30° to the camera: its depth spans 10 cm, yet the front is the whole bar, its centroid the bar's middle,
        // not its nearest end.
        // Planes z − tan 30° · x = z0 (the door at z0 = 0.35 m, the bar's front at 0.32 m).
        let plane = |z0: f64, x: usize| {
            let slope = 30f64.to_radians().tan() * (x as f64 - 32.0) / 50.0;
            1e4 * z0 / (1.0 - slope)
        };
        let mut depth = vec![0u16; W * H];
        for y in 0..H {
            for x in 0..W {
                let bar = (22..=25).contains(&y) && (12..=52).contains(&x);
                depth[y * W + x] = plane(if bar { 0.32 } else { 0.35 }, x) as u16;
            }
        }
        let view = DepthView {
            depth: &depth,
            ..view
        };
        let t = Lifter::default().lift(&detection([10.0, 20.0, 54.0, 27.0]), &view, Some(&pose));
        let u = camera()
            .project(&Point3::from(t.point_camera))
            .map(|[u, _]| u);
        assert!(u.is_some_and(|u| (u - 32.0).abs() < 2.0), "{u:?}");
        // Level, and along the door (turned 30° from odom y).
        let along_door = Vector3::new(30f64.to_radians().sin(), -30f64.to_radians().cos(), 0.0);
        let axis = Vector3::from(t.axis_odom);
        assert!(axis.dot(&along_door).abs() > 0.99, "{axis}");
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
