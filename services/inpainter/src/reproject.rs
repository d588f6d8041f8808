//! The `reproject` inpainter: the gripper painted out with what earlier frames saw behind it.
//!
//! The most recent frames are kept with their camera poses (interpolated from robot state at
//! each capture time). Their unmasked pixels with valid depth are forward-warped into the
//! current view (z-buffered; the most recent frame first, so newer content wins), filling the
//! mask's pixels and their depth. What no frame saw is filled by a fast-marching-order fill:
//! pixels are visited from the mask's edge inwards and each takes the distance-weighted mean
//! of its known neighbours (Telea's order and weights without the gradient term).

use std::collections::VecDeque;

use nalgebra::{Isometry3, Point3};
use svm_camera_model::Pinhole;

/// A kept frame.
#[derive(Clone, Debug)]
pub struct KeptFrame {
    /// The camera's frame number.
    pub sequence: u64,
    /// RGB8, `camera.width` per row.
    pub rgb: Vec<u8>,
    /// Depth in units of `depth_scale_m` (0 = none).
    pub depth: Vec<u16>,
    /// The gripper mask used for it (non-zero = masked).
    pub mask: Vec<u8>,
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// The frame's camera.
    pub camera: Pinhole,
    /// The camera pose at capture.
    pub odom_from_camera: Isometry3<f64>,
}

impl KeptFrame {
    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.camera.width as usize
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.camera.height as usize
    }
}

/// What an inpainting did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InpaintReport {
    /// Pixels under the mask.
    pub masked: u32,
    /// Masked pixels filled from kept frames.
    pub from_sources: u32,
    /// Masked pixels filled by the edge-inwards fill.
    pub by_fallback: u32,
    /// Kept frames that filled at least one pixel.
    pub sources_used: u32,
}

/// The frame history and the warping.
pub struct Reprojector {
    history: VecDeque<KeptFrame>,
    capacity: usize,
    zbuffer: Vec<f32>,
    unseen: Vec<u8>,
}

impl Reprojector {
    /// Keeps `capacity` frames (the paper: 10).
    pub fn new(capacity: usize) -> Self {
        Self {
            history: VecDeque::with_capacity(capacity),
            capacity: capacity.max(1),
            zbuffer: Vec::new(),
            unseen: Vec::new(),
        }
    }

    /// Forgets every kept frame (a new task: see [`crate::GoalWatch`]).
    pub fn clear(&mut self) {
        self.history.clear();
    }

    /// The masked pixels of the last [`Reprojector::inpaint`] that no kept frame saw (255;
    /// the edge-inwards fill painted them), one byte per pixel.
    pub fn unseen(&self) -> &[u8] {
        &self.unseen
    }

    /// Sequence numbers of the kept frames, most recent first.
    pub fn sources(&self) -> Vec<u64> {
        self.history.iter().rev().map(|f| f.sequence).collect()
    }

    /// Paints the masked pixels of `current` (rgb and depth, in place) from the kept frames,
    /// then keeps `current` (as received, before painting) for the frames after it.
    pub fn inpaint(
        &mut self,
        current: &KeptFrame,
        rgb: &mut [u8],
        depth: &mut [u16],
    ) -> InpaintReport {
        let (w, h) = (current.width(), current.height());
        let n = w * h;
        let mut report = InpaintReport {
            masked: current.mask[..n].iter().filter(|&&m| m > 0).count() as u32,
            ..InpaintReport::default()
        };
        self.zbuffer.clear();
        self.zbuffer.resize(n, f32::INFINITY);
        let mut filled = vec![false; n];
        let mut filled_count = 0u32;
        let camera_from_odom = current.odom_from_camera.inverse();
        let k = current.camera.to_f32();
        let mask_box = mask_bounds(current);
        let depth_range = depth_range(current);
        for source in self.history.iter().rev() {
            if source.width() != w || source.height() != h {
                continue;
            }
            if filled_count >= report.masked {
                break;
            }
            let current_from_source = (camera_from_odom * source.odom_from_camera).cast::<f32>();
            let ks = source.camera;
            let mut used = false;
            // Only the source pixels that can land in the mask: the mask's bounding box seen
            // from the source at the nearest and farthest depth of the scene, plus a margin.
            let Some((x0, y0, x1, y1)) = mask_box
                .and_then(|b| source_window(b, depth_range, current, source, &camera_from_odom))
            else {
                continue;
            };
            // Pixels of this frame that land in the mask are z-buffered among themselves;
            // pixels already filled by a newer frame (z frozen at -inf) are kept.
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * w + x;
                    if source.mask[i] > 0 || source.depth[i] == 0 {
                        continue;
                    }
                    let z = (source.depth[i] as f64 * source.depth_scale_m) as f32;
                    let [nx, ny] = ks.normalized([x as f64, y as f64]);
                    let p = Point3::new(nx as f32 * z, ny as f32 * z, z);
                    let q = current_from_source * p;
                    if q.z <= 0.01 {
                        continue;
                    }
                    // A 2×2 splat: the view moves closer during an approach, and single-pixel
                    // splats would leave cracks when the surface is magnified.
                    let [u, v] = k.project(&q.coords);
                    let (u0, v0) = (u.floor(), v.floor());
                    for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                        let (uu, vv) = (u0 + du, v0 + dv);
                        if uu < 0.0 || vv < 0.0 || uu >= w as f32 || vv >= h as f32 {
                            continue;
                        }
                        let j = vv as usize * w + uu as usize;
                        if current.mask[j] == 0 || self.zbuffer[j] == f32::NEG_INFINITY {
                            continue;
                        }
                        if q.z < self.zbuffer[j] {
                            self.zbuffer[j] = q.z;
                            rgb[3 * j..3 * j + 3].copy_from_slice(&source.rgb[3 * i..3 * i + 3]);
                            depth[j] = (q.z as f64 / current.depth_scale_m)
                                .round()
                                .clamp(1.0, u16::MAX as f64)
                                as u16;
                            if !filled[j] {
                                filled[j] = true;
                                filled_count += 1;
                            }
                            used = true;
                        }
                    }
                }
            }
            // Freeze what this frame filled: older frames only fill what is still empty.
            for (z, &f) in self.zbuffer.iter_mut().zip(&filled) {
                if f {
                    *z = f32::NEG_INFINITY;
                }
            }
            if used {
                report.sources_used += 1;
            }
        }
        report.from_sources = filled_count;
        // What no kept frame saw: the edge-inwards fill paints it, and it is kept as
        // `unseen` for a model to paint over (`reproject+onnx`).
        self.unseen.clear();
        self.unseen
            .extend(
                current.mask[..n]
                    .iter()
                    .zip(&filled)
                    .map(|(&m, &f)| if m > 0 && !f { 255u8 } else { 0 }),
            );
        report.by_fallback = fill_holes(&current.mask[..n], w, &mut filled, rgb, depth);

        if self.history.len() == self.capacity {
            self.history.pop_front();
        }
        self.history.push_back(current.clone());
        report
    }
}

/// The bounding box (x0, y0, x1, y1, exclusive) of the masked pixels.
fn mask_bounds(frame: &KeptFrame) -> Option<(usize, usize, usize, usize)> {
    let (w, h) = (frame.width(), frame.height());
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if frame.mask[y * w + x] > 0 {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > x0 && y1 > y0).then_some((x0, y0, x1, y1))
}

/// The nearest and farthest valid depth (m) of a frame's unmasked pixels.
fn depth_range(frame: &KeptFrame) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for (d, m) in frame.depth.iter().zip(&frame.mask) {
        if *d > 0 && *m == 0 {
            let z = *d as f64 * frame.depth_scale_m;
            lo = lo.min(z);
            hi = hi.max(z);
        }
    }
    if hi <= 0.0 {
        (0.07, 1.0)
    } else {
        (lo, hi)
    }
}

/// The window of `source` whose pixels can warp into the `mask_box` of `current`: the box's
/// corners back-projected at both ends of the depth range, seen from the source, plus 8 px.
fn source_window(
    mask_box: (usize, usize, usize, usize),
    (near, far): (f64, f64),
    current: &KeptFrame,
    source: &KeptFrame,
    camera_from_odom: &Isometry3<f64>,
) -> Option<(usize, usize, usize, usize)> {
    let source_from_current = source.odom_from_camera.inverse() * camera_from_odom.inverse();
    let (k, ks) = (current.camera, source.camera);
    let (bx0, by0, bx1, by1) = mask_box;
    let (mut u0, mut v0, mut u1, mut v1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in [(bx0, by0), (bx1, by0), (bx0, by1), (bx1, by1)] {
        for z in [near, far] {
            let q = source_from_current * k.backproject([x as f64, y as f64], z);
            let projected = ks.project(&q).filter(|_| q.z > 0.01);
            let Some([u, v]) = projected else {
                // Behind the source camera: no bound from this corner, use the whole frame.
                return Some((0, 0, source.width(), source.height()));
            };
            u0 = u0.min(u);
            v0 = v0.min(v);
            u1 = u1.max(u);
            v1 = v1.max(v);
        }
    }
    let clamp = |a: f64, n: usize| (a.max(0.0) as usize).min(n);
    let (x0, y0) = (
        clamp(u0 - 8.0, source.width()),
        clamp(v0 - 8.0, source.height()),
    );
    let (x1, y1) = (
        clamp(u1 + 9.0, source.width()),
        clamp(v1 + 9.0, source.height()),
    );
    (x1 > x0 && y1 > y0).then_some((x0, y0, x1, y1))
}

/// Fills the pixels of `mask` (non-zero) not yet `filled` in a `w`-wide image, rgb and
/// depth, from the edge inwards; returns how many it filled.
pub fn fill_holes(
    mask: &[u8],
    w: usize,
    filled: &mut [bool],
    rgb: &mut [u8],
    depth: &mut [u16],
) -> u32 {
    let h = filled.len() / w.max(1);
    let known = |i: usize, filled: &[bool]| mask[i] == 0 || filled[i];
    let mut frontier: Vec<usize> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if known(i, filled) {
                continue;
            }
            let touches = [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|(dx, dy)| {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    nx >= 0
                        && ny >= 0
                        && nx < w as isize
                        && ny < h as isize
                        && known(ny as usize * w + nx as usize, filled)
                });
            if touches {
                frontier.push(i);
            }
        }
    }
    let mut count = 0;
    let mut queued = vec![false; w * h];
    for &i in &frontier {
        queued[i] = true;
    }
    while !frontier.is_empty() {
        let mut next = Vec::new();
        let mut updates: Vec<(usize, [u8; 3], u16)> = Vec::with_capacity(frontier.len());
        for &i in &frontier {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            let (mut sum, mut wsum) = ([0.0f32; 3], 0.0f32);
            let (mut dsum, mut dw) = (0.0f32, 0.0f32);
            for dy in -2isize..=2 {
                for dx in -2isize..=2 {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx == 0 && dy == 0)
                        || nx < 0
                        || ny < 0
                        || nx >= w as isize
                        || ny >= h as isize
                    {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if !known(j, filled) {
                        continue;
                    }
                    let weight = 1.0 / ((dx * dx + dy * dy) as f32);
                    for c in 0..3 {
                        sum[c] += weight * rgb[3 * j + c] as f32;
                    }
                    wsum += weight;
                    if depth[j] > 0 {
                        dsum += weight * depth[j] as f32;
                        dw += weight;
                    }
                }
            }
            if wsum > 0.0 {
                let color = [
                    (sum[0] / wsum) as u8,
                    (sum[1] / wsum) as u8,
                    (sum[2] / wsum) as u8,
                ];
                let d = if dw > 0.0 { (dsum / dw) as u16 } else { 0 };
                updates.push((i, color, d));
            }
        }
        for (i, color, d) in updates {
            rgb[3 * i..3 * i + 3].copy_from_slice(&color);
            depth[i] = d;
            filled[i] = true;
            count += 1;
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for (dx, dy) in [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if !known(j, filled) && !queued[j] {
                    queued[j] = true;
                    next.push(j);
                }
            }
        }
        frontier = next;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    const W: usize = 160;
    const H: usize = 120;

    fn camera() -> Pinhole {
        Pinhole {
            width: W as u32,
            height: H as u32,
            fx: 100.0,
            fy: 100.0,
            cx: 80.0,
            cy: 60.0,
        }
    }

    /// A textured wall at z = 0.5 m in odom, seen from `odom_from_camera`.
    fn render(odom_from_camera: Isometry3<f64>) -> (Vec<u8>, Vec<u16>) {
        let k = camera();
        let mut rgb = vec![0u8; 3 * W * H];
        let mut depth = vec![0u16; W * H];
        for y in 0..H {
            for x in 0..W {
                let [nx, ny] = k.normalized([x as f64, y as f64]);
                let dir = odom_from_camera.rotation * Vector3::new(nx, ny, 1.0);
                let o = odom_from_camera.translation.vector;
                let t = (0.5 - o.z) / dir.z;
                let p = o + dir * t;
                let c = (((p.x * 60.0).sin() + (p.y * 45.0).cos()) * 60.0 + 128.0) as u8;
                let i = y * W + x;
                rgb[3 * i..3 * i + 3].copy_from_slice(&[c, c / 2, 255 - c]);
                let z_cam = (odom_from_camera.inverse() * Point3::from(p)).z;
                depth[i] = (z_cam / 1e-4).round() as u16;
            }
        }
        (rgb, depth)
    }

    fn frame(seq: u64, pose: Isometry3<f64>, mask: Vec<u8>) -> KeptFrame {
        let (rgb, depth) = render(pose);
        KeptFrame {
            sequence: seq,
            rgb,
            depth,
            mask,
            depth_scale_m: 1e-4,
            camera: camera(),
            odom_from_camera: pose,
        }
    }

    #[test]
    fn a_known_pose_change_is_reconstructed_inside_the_mask() {
        let mut r = Reprojector::new(10);
        let no_mask = vec![0u8; W * H];
        let a = Isometry3::identity();
        let b = Isometry3::from_parts(
            Translation3::new(0.02, -0.015, 0.03),
            UnitQuaternion::from_euler_angles(0.02, -0.03, 0.01),
        );
        r.inpaint(
            &frame(1, a, no_mask.clone()),
            &mut vec![0; 3 * W * H],
            &mut vec![0; W * H],
        );
        // The gripper covers the bottom middle of the second view.
        let mut mask = vec![0u8; W * H];
        for y in 70..H {
            for x in 50..110 {
                mask[y * W + x] = 255;
            }
        }
        let current = frame(2, b, mask.clone());
        let (truth_rgb, truth_depth) = (current.rgb.clone(), current.depth.clone());
        let mut rgb = current.rgb.clone();
        let mut depth = current.depth.clone();
        for i in 0..W * H {
            if mask[i] > 0 {
                rgb[3 * i..3 * i + 3].copy_from_slice(&[0, 0, 0]);
                depth[i] = 0;
            }
        }
        let report = r.inpaint(&current, &mut rgb, &mut depth);
        assert_eq!(report.masked, 60 * 50);
        assert!(
            report.from_sources as f64 > 0.9 * report.masked as f64,
            "{report:?}"
        );
        assert_eq!(report.sources_used, 1);
        assert_eq!(
            report.from_sources + report.by_fallback,
            report.masked,
            "every masked pixel is filled"
        );
        let (mut err, mut derr) = (0.0, 0.0);
        for i in 0..W * H {
            if mask[i] > 0 {
                err += (rgb[3 * i] as f64 - truth_rgb[3 * i] as f64).abs();
                derr += (depth[i] as f64 - truth_depth[i] as f64).abs() * 1e-4;
            }
        }
        let n = report.masked as f64;
        // Nearest-pixel forward warping of a texture with ~25 px periods: a few levels.
        assert!(err / n < 12.0, "mean colour error {} levels", err / n);
        assert!(derr / n < 0.002, "mean depth error {} m", derr / n);
    }

    #[test]
    fn what_no_frame_saw_is_filled_from_the_edge() {
        let mut r = Reprojector::new(10);
        let mut mask = vec![0u8; W * H];
        for y in 40..80 {
            for x in 60..100 {
                mask[y * W + x] = 255;
            }
        }
        let current = frame(1, Isometry3::identity(), mask.clone());
        let mut rgb = current.rgb.clone();
        let mut depth = current.depth.clone();
        let report = r.inpaint(&current, &mut rgb, &mut depth);
        assert_eq!(report.from_sources, 0);
        assert_eq!(report.by_fallback, report.masked);
        // Depth of a flat wall is filled close to the truth.
        let i = 60 * W + 80;
        assert!((depth[i] as f64 * 1e-4 - 0.5).abs() < 0.01, "{}", depth[i]);
    }
}
