//! The clicked-target tracker: the click plus N points sampled around it, tracked together
//! by pyramidal LK with a forward–backward check; the target moves by the median motion of
//! the inliers, and is lost when too few points survive.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::ego::{self, EgoMotion, EgoParams, Pinhole};
use crate::klt::{corner_score, track_point_checked, Gray, LkParams, Pyramid};

/// A frame's depth image (units of `scale_m`, 0 = none) and the camera that took it.
#[derive(Clone, Copy, Debug)]
pub struct Depth<'a> {
    /// Depth, row-major (0 = none).
    pub depth: &'a [u16],
    /// Metres per depth unit.
    pub scale_m: f64,
    /// The frame's camera.
    pub camera: Pinhole,
}

impl Depth<'_> {
    /// The median valid depth in the 9×9 pixels around `p` (m).
    pub fn median_at(&self, p: [f32; 2]) -> Option<f64> {
        self.median_around(p, self.camera.width as usize, None)
    }

    fn at(&self, p: [f32; 2], width: usize) -> Option<f64> {
        self.at_index(p[1].round() as usize * width + p[0].round() as usize)
    }

    /// The depth of pixel `i` (row-major), if it has one (m).
    pub fn at_index(&self, i: usize) -> Option<f64> {
        let d = *self.depth.get(i)?;
        (d > 0).then_some(d as f64 * self.scale_m)
    }

    /// Median valid, unmasked depth in a 9×9 window at `p`.
    fn median_around(&self, p: [f32; 2], width: usize, mask: Option<&[u8]>) -> Option<f64> {
        let mut v = Vec::new();
        for dy in -4i32..=4 {
            for dx in -4i32..=4 {
                let q = [p[0] + dx as f32, p[1] + dy as f32];
                if q[0] < 0.0 || q[1] < 0.0 {
                    continue;
                }
                let i = q[1].round() as usize * width + q[0].round() as usize;
                if mask.is_some_and(|m| m.get(i).is_some_and(|&x| x > 0)) {
                    continue;
                }
                if let Some(z) = self.at(q, width) {
                    v.push(z);
                }
            }
        }
        if v.is_empty() {
            return None;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        Some(v[v.len() / 2])
    }
}

/// Tracker parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerParams {
    /// New points must lie within this depth of the target's surface (m).
    pub same_surface_m: f64,
    /// Points sampled around the click (the paper: 40).
    pub points: usize,
    /// Radius of the disc they are sampled in (pixels).
    pub radius_px: f32,
    /// Lost when fewer than this fraction of the points are inliers.
    pub min_inlier_fraction: f32,
    /// A point is an outlier when its motion is further than this from the median (pixels).
    pub outlier_px: f32,
    /// Scene points tracked over the whole unmasked image for the camera's motion (0: off).
    pub scene_points: usize,
    /// The points around the target are trusted over the scene motion when they agree with
    /// it within this (pixels).
    pub agree_px: f32,
    /// When the frame tracked into becomes the keyframe.
    pub keyframe: KeyframeParams,
    /// Lucas–Kanade parameters.
    pub lk: LkParams,
    /// Camera-motion fit parameters.
    pub ego: EgoParams,
}

/// When a tracked frame replaces the keyframe: the points are tracked from the keyframe
/// until the view has moved or scaled this much, or this many frames have passed (the
/// lighting and the gripper change the keyframe's look too).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyframeParams {
    /// The target moved this far from its keyframe pixel (pixels).
    pub moved_px: f32,
    /// The view scaled by this fraction about the target.
    pub scaled: f32,
    /// Frames tracked from one keyframe at most.
    pub frames: usize,
}

impl Default for KeyframeParams {
    fn default() -> Self {
        Self {
            moved_px: 8.0,
            scaled: 0.05,
            frames: 4,
        }
    }
}

impl TrackerParams {
    /// Inliers a track of `points` points needs not to be lost.
    pub fn needed_inliers(&self, points: usize) -> usize {
        ((points as f32 * self.min_inlier_fraction).ceil() as usize).max(5)
    }
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            same_surface_m: 0.015,
            points: 40,
            radius_px: 20.0,
            min_inlier_fraction: 0.25,
            outlier_px: 2.0,
            scene_points: 60,
            agree_px: 3.0,
            keyframe: KeyframeParams::default(),
            lk: LkParams::default(),
            ego: EgoParams::default(),
        }
    }
}

/// Euclidean distance of two pixels.
fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance to the gripper mask within which a failing track counts as occluded, not lost.
pub const NEAR_MASK_PX: f32 = 15.0;

/// Pixel `p` (rounded) of a `width`×`height` mask is set; off the image it is not.
pub fn pixel_in_mask(mask: &[u8], width: usize, height: usize, p: [f32; 2]) -> bool {
    let (x, y) = (p[0].round() as isize, p[1].round() as isize);
    if x < 0 || y < 0 || x >= width as isize || y >= height as isize {
        return false;
    }
    mask.get(y as usize * width + x as usize)
        .is_some_and(|&m| m > 0)
}

/// In the mask or within [`NEAR_MASK_PX`] of it: the gripper's edge hides the points around
/// the target before the target itself.
pub fn near_mask(mask: &[u8], width: usize, height: usize, p: [f32; 2]) -> bool {
    let d = NEAR_MASK_PX;
    [[0.0, 0.0], [0.0, d], [d, 0.0], [-d, 0.0], [0.0, -d]]
        .iter()
        .any(|o| pixel_in_mask(mask, width, height, [p[0] + o[0], p[1] + o[1]]))
}

/// Where Median Flow puts the target (see [`median_flow`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MedianFlow {
    /// The target's new pixel (the old one when no point was tracked).
    pub target: [f32; 2],
    /// The view's scale change about the target (1: none).
    pub scale: f32,
    /// The indices of the tracked points that agree with it.
    pub inliers: Vec<usize>,
}

/// Median Flow over points tracked from one frame to another, `(before, after)` each: the
/// points move with the target under a translation and a scale change, so each point votes
/// for where the target went and the median vote wins. During an approach the view expands,
/// and when the gripper hides one side of the target the points all sit on the other, where
/// a plain median translation would drag the target outwards. Votes within `outlier_px` (more
/// under a large scale change) are the inliers.
pub fn median_flow(
    tracked: &[([f32; 2], [f32; 2])],
    target: [f32; 2],
    params: &TrackerParams,
) -> MedianFlow {
    if tracked.is_empty() {
        return MedianFlow {
            target,
            scale: 1.0,
            inliers: Vec::new(),
        };
    }
    let median = |mut v: Vec<f32>| -> f32 {
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let mut ratios = Vec::new();
    for (i, (pi, qi)) in tracked.iter().enumerate() {
        for (pj, qj) in tracked.iter().skip(i + 1).step_by(1 + tracked.len() / 16) {
            let before = distance(*pi, *pj);
            if before > 5.0 {
                let after = distance(*qi, *qj);
                ratios.push(after / before);
            }
        }
    }
    let scale = if ratios.is_empty() {
        1.0
    } else {
        median(ratios).clamp(0.8, 1.25)
    };
    let t0 = target;
    let vote =
        |p: &[f32; 2], q: &[f32; 2]| [q[0] + scale * (t0[0] - p[0]), q[1] + scale * (t0[1] - p[1])];
    let mx = median(tracked.iter().map(|(p, q)| vote(p, q)[0]).collect()) - t0[0];
    let my = median(tracked.iter().map(|(p, q)| vote(p, q)[1]).collect()) - t0[1];
    let moved = [t0[0] + mx, t0[1] + my];
    let tolerance = params
        .outlier_px
        .max(0.1 * (scale - 1.0).abs() * params.radius_px);
    let inliers = tracked
        .iter()
        .enumerate()
        .filter(|(_, (p, q))| distance(vote(p, q), moved) <= tolerance)
        .map(|(i, _)| i)
        .collect();
    MedianFlow {
        target: moved,
        scale,
        inliers,
    }
}

/// The result of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackUpdate {
    /// The target pixel.
    pub target: [f32; 2],
    /// Points that agree with its motion.
    pub inliers: usize,
    /// Too few points survived.
    pub lost: bool,
    /// The target pixel lies in the gripper mask: it moves with the points around it.
    pub occluded: bool,
    /// Scene points that agreed on the camera's motion (0: no motion estimate).
    pub scene_inliers: usize,
    /// The target followed the camera's motion, not the points around it.
    pub from_scene_motion: bool,
}

/// A point tracked from the keyframe: its pixel there and its latest pixel (the next
/// search's starting guess).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Track {
    key: [f32; 2],
    now: [f32; 2],
}

impl Track {
    /// A point found in the keyframe itself.
    fn at(p: [f32; 2]) -> Self {
        Self { key: p, now: p }
    }
}

/// The frame the points are tracked from, with the target's pixel and depth in it.
///
/// Tracking each frame from the one before adds every step's sub-pixel error to the last, so
/// the target drifts by more the more frames a second brings; tracked from a keyframe, the
/// error stays that of one step until the keyframe is replaced.
struct Keyframe {
    pyramid: Pyramid,
    depth: Option<(Vec<u16>, f64)>,
    target: [f32; 2],
    target_z: Option<f64>,
    /// Frames tracked from it so far.
    age: usize,
}

/// Tracks one clicked target across frames.
pub struct PointTracker {
    params: TrackerParams,
    key: Keyframe,
    /// The latest frame when it is not the keyframe: a refined click makes it the keyframe.
    latest: Option<Pyramid>,
    target: [f32; 2],
    /// The target's depth in the latest frame (m).
    target_z: Option<f64>,
    points: Vec<Track>,
    /// Points over the whole image, for the camera's motion.
    scene: Vec<Track>,
    rng: ChaCha8Rng,
    lost: bool,
}

impl PointTracker {
    /// Starts at `click` on `frame`; points are sampled off the gripper `mask` and, given the
    /// frame's depth, on the clicked surface only.
    pub fn new(
        frame: Gray,
        click: [f32; 2],
        params: TrackerParams,
        seed: u64,
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> Self {
        let pyramid = Pyramid::with_mask(frame, mask, params.lk.levels);
        let target_z = depth.and_then(|d| d.median_around(click, pyramid.levels[0].width, mask));
        let mut tracker = Self {
            params,
            key: Keyframe {
                pyramid,
                depth: depth.map(|d| (d.depth.to_vec(), d.scale_m)),
                target: click,
                target_z,
                age: 0,
            },
            latest: None,
            target: click,
            target_z,
            points: Vec::new(),
            scene: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            lost: false,
        };
        if !tracker.in_mask(mask, click) {
            tracker.points.push(Track::at(click));
        }
        tracker.refill(mask, depth);
        tracker.refill_scene(mask, depth);
        tracker
    }

    /// Tops the scene points up: the best-textured unmasked pixel with depth of each cell of
    /// a coarse grid, so that they spread over the whole view. Only on a fresh keyframe.
    fn refill_scene(&mut self, mask: Option<&[u8]>, depth: Option<Depth<'_>>) {
        let Some(depth) = depth else { return };
        if !self.scene_wanted() {
            return;
        }
        let level = &self.key.pyramid.levels[0];
        let (w, h) = (level.width, level.height);
        let cell = 40usize;
        let mut candidates: Vec<(f32, [f32; 2])> = Vec::new();
        for cy in 0..h / cell {
            for cx in 0..w / cell {
                let mut best: Option<(f32, [f32; 2])> = None;
                for _ in 0..6 {
                    let p = [
                        (cx * cell) as f32 + self.rng.random::<f32>() * cell as f32,
                        (cy * cell) as f32 + self.rng.random::<f32>() * cell as f32,
                    ];
                    if p[0] < 8.0 || p[1] < 8.0 || p[0] > w as f32 - 9.0 || p[1] > h as f32 - 9.0 {
                        continue;
                    }
                    if self.near_mask(mask, p) || depth.at(p, w).is_none() {
                        continue;
                    }
                    let s = corner_score(level, p, self.params.lk.half_window);
                    if best.is_none_or(|(b, _)| s > b) {
                        best = Some((s, p));
                    }
                }
                candidates.extend(best.filter(|(s, _)| *s > 4.0 * self.params.lk.min_eigen));
            }
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        let wanted = self.params.scene_points.saturating_sub(self.scene.len());
        self.scene.extend(
            candidates
                .into_iter()
                .take(wanted)
                .map(|(_, p)| Track::at(p)),
        );
    }

    /// Fewer scene points than a refill tops up from.
    fn scene_wanted(&self) -> bool {
        self.params.scene_points > 0 && self.scene.len() < self.params.scene_points * 3 / 4
    }

    /// Fewer target points than a refill tops up from.
    fn points_wanted(&self) -> bool {
        self.points.len() < (self.params.points + 1) * 3 / 4
    }

    /// Tracks the scene points from the keyframe into `next` and fits the camera's motion
    /// since the keyframe to them.
    fn scene_motion(
        &mut self,
        next: &Pyramid,
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> Option<EgoMotion> {
        let (Some((key_depth, scale)), Some(depth)) = (self.key.depth.as_ref(), depth) else {
            self.scene.clear();
            return None;
        };
        let width = self.key.pyramid.levels[0].width;
        let key_depth = Depth {
            depth: key_depth,
            scale_m: *scale,
            camera: depth.camera,
        };
        let mut from = Vec::new();
        let mut tracked = Vec::new();
        for t in &self.scene {
            let Some(z) = key_depth.at(t.key, width) else {
                continue;
            };
            let Some(q) =
                track_point_checked(&self.key.pyramid, next, t.key, t.now, &self.params.lk)
            else {
                continue;
            };
            if self.in_mask(mask, q) {
                continue;
            }
            from.push(
                depth
                    .camera
                    .backproject([t.key[0] as f64, t.key[1] as f64], z),
            );
            tracked.push(Track { key: t.key, now: q });
        }
        let observed: Vec<[f64; 2]> = tracked
            .iter()
            .map(|t| [t.now[0] as f64, t.now[1] as f64])
            .collect();
        // `current_from_previous` is the current camera from the keyframe's.
        let motion = ego::estimate(&from, &observed, &depth.camera, &self.params.ego);
        // Keep the points that agree with the motion (all of them when there is none).
        self.scene = match motion {
            Some(m) => from
                .iter()
                .zip(&tracked)
                .filter(|(p, t)| {
                    depth
                        .camera
                        .project(&(m.current_from_previous * **p))
                        .is_some_and(|uv| {
                            ((uv[0] - t.now[0] as f64).powi(2) + (uv[1] - t.now[1] as f64).powi(2))
                                .sqrt()
                                <= self.params.ego.inlier_px
                        })
                })
                .map(|(_, t)| *t)
                .collect(),
            None => tracked,
        };
        motion
    }

    /// Tops the points up to the configured count: random candidates in a disc around the
    /// target (widening while the gripper covers part of it), off the mask, best-textured
    /// first (Shi–Tomasi score), since flat paint and plastic give LK nothing to hold on to.
    /// Only on a fresh keyframe.
    fn refill(&mut self, mask: Option<&[u8]>, depth: Option<Depth<'_>>) {
        let level = &self.key.pyramid.levels[0];
        let (w, h) = (level.width as f32, level.height as f32);
        let width = level.width;
        // Points on the target's surface only: on a book spine or a switch plate, points on
        // the recessed surroundings move with another parallax and drag the median off.
        let surface = depth.and_then(|d| d.median_around(self.target, width, mask).map(|z| (d, z)));
        let wanted = (self.params.points + 1).saturating_sub(self.points.len());
        if wanted == 0 {
            return;
        }
        let mut candidates: Vec<(f32, [f32; 2])> = Vec::new();
        let mut tries = 0;
        while candidates.len() < 4 * wanted && tries < 40 * wanted {
            tries += 1;
            let radius = self.params.radius_px * (1.0 + tries as f32 / (8.0 * wanted as f32));
            let r = radius * self.rng.random::<f32>().sqrt();
            let a = self.rng.random::<f32>() * std::f32::consts::TAU;
            let p = [self.target[0] + r * a.cos(), self.target[1] + r * a.sin()];
            if !(p[0] > 8.0 && p[1] > 8.0 && p[0] < w - 8.0 && p[1] < h - 8.0) {
                continue;
            }
            if mask.is_some_and(|m| m[p[1] as usize * width + p[0] as usize] > 0) {
                continue;
            }
            // Off-surface points are a last resort: they count for a fifth of their texture,
            // so they are taken only where the clicked surface itself is featureless.
            let mut score = corner_score(level, p, self.params.lk.half_window);
            if let Some((d, z)) = surface {
                let zp = d.at(p, width);
                if zp.is_none_or(|zp| (zp - z).abs() > self.params.same_surface_m) {
                    score *= 0.2;
                }
            }
            candidates.push((score, p));
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        self.points.extend(
            candidates
                .into_iter()
                .take(wanted)
                .map(|(_, p)| Track::at(p)),
        );
    }

    /// Makes `frame` (with its `depth`) the keyframe: every point is tracked from where it is
    /// now.
    fn rekey(&mut self, frame: Pyramid, depth: Option<Depth<'_>>) {
        let depth = depth.map(|d| {
            // The old keyframe's buffer is reused: a depth image per keyframe, not per frame.
            let mut buffer = self.key.depth.take().map(|(b, _)| b).unwrap_or_default();
            buffer.clear();
            buffer.extend_from_slice(d.depth);
            (buffer, d.scale_m)
        });
        self.key = Keyframe {
            pyramid: frame,
            depth,
            target: self.target,
            target_z: self.target_z,
            age: 0,
        };
        self.latest = None;
        for t in self.points.iter_mut().chain(self.scene.iter_mut()) {
            t.key = t.now;
        }
    }

    /// See [`near_mask`].
    fn near_mask(&self, mask: Option<&[u8]>, p: [f32; 2]) -> bool {
        let l = &self.key.pyramid.levels[0];
        mask.is_some_and(|m| near_mask(m, l.width, l.height, p))
    }

    fn in_mask(&self, mask: Option<&[u8]>, p: [f32; 2]) -> bool {
        let l = &self.key.pyramid.levels[0];
        mask.is_some_and(|m| pixel_in_mask(m, l.width, l.height, p))
    }

    /// Moves the target to `to` (a refined click) in the latest frame, whose `depth` this
    /// is: the points keep tracking, and vote for where `to` goes from now on.
    pub fn move_target(&mut self, to: [f32; 2], depth: Option<Depth<'_>>) {
        self.target = to;
        let width = self.key.pyramid.levels[0].width;
        if let Some(z) = depth.and_then(|d| d.median_around(to, width, None)) {
            self.target_z = Some(z);
        }
        match self.latest.take() {
            Some(latest) => self.rekey(latest, depth),
            // The latest frame is the keyframe.
            None => {
                self.key.target = to;
                self.key.target_z = self.target_z;
            }
        }
    }

    /// Whether the target pixel lies in the gripper `mask`.
    pub fn target_in_mask(&self, mask: &[u8]) -> bool {
        self.in_mask(Some(mask), self.target)
    }

    /// The target pixel.
    pub fn target(&self) -> [f32; 2] {
        self.target
    }

    /// The tracked points around it, where they are in the latest frame.
    pub fn points(&self) -> Vec<[f32; 2]> {
        self.points.iter().map(|t| t.now).collect()
    }

    /// Tracks into `frame`, from the keyframe. Points that land in the gripper `mask` are
    /// dropped (they would follow the gripper, which moves with the camera); the target then
    /// moves with the points around it, as the scene is rigid. The frame becomes the
    /// keyframe once the view has moved or scaled enough since the last one, too many
    /// points were dropped, or the scene's motion had to place the target.
    pub fn update(
        &mut self,
        frame: Gray,
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> TrackUpdate {
        if self.lost {
            // Nothing is tracked from a lost track, so the frame is not even pyramided.
            return TrackUpdate {
                target: self.target,
                inliers: 0,
                lost: true,
                occluded: false,
                scene_inliers: 0,
                from_scene_motion: false,
            };
        }
        let next = Pyramid::with_mask(frame, mask, self.params.lk.levels);
        self.key.age += 1;
        let motion = self.scene_motion(&next, mask, depth);
        // Where the camera's motion puts the target, from its depth in the keyframe.
        let predicted = match (motion, self.key.target_z, depth) {
            (Some(m), Some(z), Some(d)) => {
                let p = d
                    .camera
                    .backproject([self.key.target[0] as f64, self.key.target[1] as f64], z);
                let q = m.current_from_previous * p;
                d.camera
                    .project(&q)
                    .map(|uv| ([uv[0] as f32, uv[1] as f32], q.z))
            }
            _ => None,
        };
        let scene_inliers = motion.map_or(0, |m| m.inliers);
        let visible: Vec<Track> = self
            .points
            .iter()
            .copied()
            .filter(|t| !self.in_mask(mask, t.now))
            .collect();
        let tracked: Vec<Track> = visible
            .iter()
            .filter_map(|t| {
                track_point_checked(&self.key.pyramid, &next, t.key, t.now, &self.params.lk)
                    .map(|q| Track { key: t.key, now: q })
            })
            .filter(|t| !self.in_mask(mask, t.now))
            .collect();
        let pairs: Vec<([f32; 2], [f32; 2])> = tracked.iter().map(|t| (t.key, t.now)).collect();
        let flow = median_flow(&pairs, self.key.target, &self.params);
        let inliers = flow.inliers.len();
        // Lost when too few of the points still off the gripper were tracked.
        let needed = self.params.needed_inliers(visible.len());
        let local = (inliers >= needed).then_some(flow.target);
        // The points around the target are precise where the target has texture; where they
        // disagree with the whole scene's motion, or are too few, the scene wins.
        let chosen = match (local, predicted) {
            (Some(l), Some((p, _))) if distance(l, p) <= self.params.agree_px => Some((l, false)),
            (_, Some((p, _))) => Some((p, true)),
            (Some(l), None) => Some((l, false)),
            (None, None) => None,
        };
        let Some((target, from_scene_motion)) = chosen else {
            // No estimate: the points keep their last pixels, tracked from this frame on.
            self.rekey(next, depth);
            self.refill_scene(mask, depth);
            if self.near_mask(mask, self.target) {
                // The target went behind the gripper and the scene around it is covered or
                // untextured: its position is unknown but it is not lost.
                return TrackUpdate {
                    target: self.target,
                    inliers: 0,
                    lost: false,
                    occluded: true,
                    scene_inliers,
                    from_scene_motion: false,
                };
            }
            self.lost = true;
            return TrackUpdate {
                target: self.target,
                inliers,
                lost: true,
                occluded: false,
                scene_inliers,
                from_scene_motion: false,
            };
        };
        self.target = target;
        let width = self.key.pyramid.levels[0].width;
        let measured = depth
            .filter(|_| !self.in_mask(mask, target))
            .and_then(|d| d.median_around(target, width, mask));
        self.target_z = match (measured, predicted) {
            (Some(m), Some((_, z))) if (m - z).abs() > 0.02 => Some(z),
            (Some(m), _) => Some(m),
            (None, Some((_, z))) => Some(z),
            (None, None) => self.target_z,
        };
        // Points that did not follow the target are dropped and sampled anew around it.
        self.points = if from_scene_motion {
            Vec::new()
        } else {
            flow.inliers.iter().map(|&i| tracked[i]).collect()
        };
        let moved = distance(target, self.key.target) > self.params.keyframe.moved_px
            || (flow.scale - 1.0).abs() > self.params.keyframe.scaled
            || self.key.age >= self.params.keyframe.frames;
        if from_scene_motion || moved || self.points_wanted() || self.scene_wanted() {
            self.rekey(next, depth);
            if self.points_wanted() {
                self.refill(mask, depth);
            }
            self.refill_scene(mask, depth);
        } else {
            self.latest = Some(next);
        }
        TrackUpdate {
            target,
            inliers,
            lost: false,
            occluded: self.in_mask(mask, target),
            scene_inliers,
            from_scene_motion,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_flow_follows_a_zoom_and_ignores_a_runaway_point() {
        let params = TrackerParams::default();
        // Eight points around the target at (100, 100), spread by 1.2 about it and moved 3 px
        // right; a ninth runs away.
        let mut tracked: Vec<([f32; 2], [f32; 2])> = (0..8)
            .map(|k| {
                let a = k as f32 * std::f32::consts::FRAC_PI_4;
                let p = [100.0 + 10.0 * a.cos(), 100.0 + 10.0 * a.sin()];
                (p, [103.0 + 12.0 * a.cos(), 100.0 + 12.0 * a.sin()])
            })
            .collect();
        tracked.push(([100.0, 110.0], [300.0, -40.0]));
        let flow = median_flow(&tracked, [100.0, 100.0], &params);
        assert!(
            (flow.target[0] - 103.0).abs() < 0.5 && (flow.target[1] - 100.0).abs() < 0.5,
            "{flow:?}"
        );
        assert_eq!(flow.inliers.len(), 8, "the runaway point is no inlier");
        // Nothing tracked: the target stays.
        assert_eq!(median_flow(&[], [5.0, 6.0], &params).target, [5.0, 6.0]);
    }

    #[test]
    fn the_mask_is_read_at_the_rounded_pixel_and_near_it() {
        let (w, h) = (40, 30);
        let mut mask = vec![0u8; w * h];
        mask[10 * w + 20] = 255;
        assert!(pixel_in_mask(&mask, w, h, [19.6, 10.4]));
        assert!(!pixel_in_mask(&mask, w, h, [18.0, 10.0]));
        assert!(!pixel_in_mask(&mask, w, h, [-1.0, 10.0]));
        // Past the right edge is off the image, not the next row.
        assert!(!pixel_in_mask(&mask, w, h, [60.0, 9.0]));
        assert!(near_mask(&mask, w, h, [5.0, 10.0]));
        assert!(!near_mask(&mask, w, h, [2.0, 28.0]));
    }

    /// A smooth random texture (sum of blobs), shifted by (dx, dy) with bilinear resampling.
    fn texture(w: usize, h: usize, dx: f32, dy: f32, seed: u64) -> Gray {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let blobs: Vec<(f32, f32, f32, f32)> = (0..400)
            .map(|_| {
                (
                    rng.random::<f32>() * w as f32,
                    rng.random::<f32>() * h as f32,
                    3.0 + 6.0 * rng.random::<f32>(),
                    40.0 + 80.0 * rng.random::<f32>(),
                )
            })
            .collect();
        let mut data = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (x as f32 - dx, y as f32 - dy);
                let mut v = 60.0;
                for &(bx, by, r, a) in &blobs {
                    let d2 = (px - bx).powi(2) + (py - by).powi(2);
                    if d2 < 9.0 * r * r {
                        v += a * (-d2 / (2.0 * r * r)).exp();
                    }
                }
                data[y * w + x] = v.min(255.0);
            }
        }
        Gray {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn known_translations_are_tracked_to_subpixel_accuracy() {
        let params = LkParams::default();
        for (dx, dy) in [
            (0.0, 0.0),
            (1.3, -0.7),
            (4.6, 2.2),
            (-9.4, 6.1),
            (15.0, -12.5),
        ] {
            let a = Pyramid::new(texture(320, 240, 0.0, 0.0, 1), params.levels);
            let b = Pyramid::new(texture(320, 240, dx, dy, 1), params.levels);
            let mut errors = Vec::new();
            for p in [
                [100.0, 100.0],
                [160.0, 120.0],
                [220.0, 150.0],
                [140.0, 80.0],
            ] {
                if let Some(q) = track_point_checked(&a, &b, p, p, &params) {
                    errors.push(((q[0] - p[0] - dx).powi(2) + (q[1] - p[1] - dy).powi(2)).sqrt());
                }
            }
            assert!(errors.len() >= 3, "({dx}, {dy}): tracked {}", errors.len());
            assert!(
                errors.iter().all(|&e| e < 0.2),
                "({dx}, {dy}): errors {errors:?}"
            );
        }
    }

    #[test]
    fn a_guess_reaches_a_displacement_beyond_the_pyramid() {
        let params = LkParams::default();
        let a = Pyramid::new(texture(320, 240, 0.0, 0.0, 1), params.levels);
        let b = Pyramid::new(texture(320, 240, 110.0, 0.0, 1), params.levels);
        let p = [100.0f32, 120.0];
        let without = track_point_checked(&a, &b, p, p, &params);
        assert!(
            without.is_none_or(|q| (q[0] - 210.0).abs() > 1.0),
            "110 px is out of the pyramid's reach: {without:?}"
        );
        let q = track_point_checked(&a, &b, p, [205.0, 122.0], &params).expect("tracked");
        assert!(
            (q[0] - 210.0).abs() < 0.1 && (q[1] - 120.0).abs() < 0.1,
            "{q:?}"
        );
    }

    #[test]
    fn tracking_from_a_keyframe_does_not_add_up_each_frames_error() {
        // The view wobbles by sub-pixel steps through three noisy frames and comes back to the
        // first one exactly: tracked frame to frame, each step's error adds to the last; from
        // the keyframe (the first frame, as the view moved under 8 px) the target comes back
        // to the click.
        let click = [160.0f32, 120.0];
        let mut noise = ChaCha8Rng::seed_from_u64(3);
        let first = texture(320, 240, 0.0, 0.0, 9);
        let mut frames: Vec<Gray> = [[0.3f32, -0.2], [0.7, 0.1], [0.4, 0.3]]
            .iter()
            .map(|d| {
                let mut frame = texture(320, 240, d[0], d[1], 9);
                for v in &mut frame.data {
                    *v += 12.0 * (noise.random::<f32>() - 0.5);
                }
                frame
            })
            .collect();
        frames.push(first.clone());
        let run = |keyframe: KeyframeParams| {
            let params = TrackerParams {
                scene_points: 0,
                keyframe,
                ..TrackerParams::default()
            };
            let mut tracker = PointTracker::new(first.clone(), click, params, 2, None, None);
            for (k, frame) in frames.iter().enumerate() {
                let u = tracker.update(frame.clone(), None, None);
                assert!(!u.lost, "frame {k}: {u:?}");
            }
            let t = tracker.target();
            (t[0] - click[0]).hypot(t[1] - click[1])
        };
        let keyed = run(KeyframeParams::default());
        let every_frame = run(KeyframeParams {
            moved_px: 0.0,
            scaled: 0.0,
            frames: 1,
        });
        assert!(
            keyed < 1e-4 && every_frame > 1e-3,
            "from the keyframe {keyed} px, frame to frame {every_frame} px"
        );
    }

    #[test]
    fn a_window_on_a_straight_edge_is_refused() {
        // A soft vertical edge with a faint horizontal ripple: enough texture for the
        // absolute threshold, but the motion along the edge is not observable.
        let edge = |dx: f32| Gray {
            width: 160,
            height: 160,
            data: (0..160 * 160)
                .map(|i| {
                    let (x, y) = ((i % 160) as f32 - dx, (i / 160) as f32);
                    40.0 + 160.0 / (1.0 + (-(x - 80.0) / 2.0).exp()) + 2.0 * (y / 3.0).sin()
                })
                .collect(),
        };
        let params = LkParams::default();
        let (a, b) = (
            Pyramid::new(edge(0.0), params.levels),
            Pyramid::new(edge(2.0), params.levels),
        );
        assert_eq!(
            track_point_checked(&a, &b, [80.0, 80.0], [80.0, 80.0], &params),
            None
        );
        let permissive = LkParams {
            min_eigen_ratio: 0.0,
            ..params
        };
        assert!(track_point_checked(&a, &b, [80.0, 80.0], [80.0, 80.0], &permissive).is_some());
    }

    #[test]
    fn a_static_gripper_beside_the_points_does_not_drag_them() {
        // The scene moves by (6, -4) px; a dark gripper blob stays put below the points, and
        // appears only in the second frame (the first was inpainted), as when the
        // inpainter has no pose for a frame. Its mask keeps it out of every pyramid level.
        let params = LkParams::default();
        let (dx, dy) = (6.0, -4.0);
        let mut mask = vec![0u8; 320 * 240];
        let mut second = texture(320, 240, dx, dy, 8);
        for y in 150..240 {
            for x in 110..210 {
                mask[y * 320 + x] = 255;
                second.data[y * 320 + x] = 15.0;
            }
        }
        let a = Pyramid::with_mask(texture(320, 240, 0.0, 0.0, 8), Some(&mask), params.levels);
        let b = Pyramid::with_mask(second, Some(&mask), params.levels);
        let mut errors = Vec::new();
        for p in [
            [150.0, 130.0],
            [170.0, 125.0],
            [130.0, 135.0],
            [160.0, 110.0],
        ] {
            if let Some(q) = track_point_checked(&a, &b, p, p, &params) {
                errors.push(((q[0] - p[0] - dx).powi(2) + (q[1] - p[1] - dy).powi(2)).sqrt());
            }
        }
        assert!(errors.len() >= 3, "tracked {}", errors.len());
        assert!(errors.iter().all(|&e| e < 0.3), "errors {errors:?}");
    }

    #[test]
    fn a_masked_target_moves_with_the_points_around_it() {
        // The gripper mask covers the target and the half below it.
        let mut mask = vec![0u8; 320 * 240];
        for y in 112..240 {
            for x in 140..180 {
                mask[y * 320 + x] = 255;
            }
        }
        let mut tracker = PointTracker::new(
            texture(320, 240, 0.0, 0.0, 3),
            [160.0, 120.0],
            TrackerParams::default(),
            9,
            Some(&mask),
            None,
        );
        let mut shift = [0.0f32, 0.0];
        for step in 1..=6 {
            shift = [step as f32 * -1.5, step as f32 * 2.0];
            let u = tracker.update(texture(320, 240, shift[0], shift[1], 3), Some(&mask), None);
            assert!(!u.lost && u.occluded, "step {step}: {u:?}");
        }
        let t = tracker.target();
        assert!(
            (t[0] - 160.0 - shift[0]).abs() < 0.5 && (t[1] - 120.0 - shift[1]).abs() < 0.5,
            "{t:?}"
        );
        assert!(tracker
            .points()
            .iter()
            .all(|p| mask[p[1].round() as usize * 320 + p[0].round() as usize] == 0));
    }

    #[test]
    fn points_are_sampled_on_the_clicked_surface_only() {
        // Left of x = 160 the surface is at 0.30 m, right of it at 0.36 m (a recessed shelf).
        let depth: Vec<u16> = (0..320 * 240)
            .map(|i| if i % 320 < 160 { 3000 } else { 3600 })
            .collect();
        let tracker = PointTracker::new(
            texture(320, 240, 0.0, 0.0, 4),
            [150.0, 120.0],
            TrackerParams::default(),
            5,
            None,
            Some(Depth {
                depth: &depth,
                scale_m: 1e-4,
                camera: TEST_CAMERA,
            }),
        );
        assert!(tracker.points().len() > 20);
        let on_surface = tracker
            .points()
            .iter()
            .filter(|p| p[0].round() < 160.0)
            .count();
        assert!(
            on_surface * 10 >= tracker.points().len() * 9,
            "{:?}",
            tracker.points()
        );
    }

    const TEST_CAMERA: Pinhole = Pinhole {
        width: 320,
        height: 240,
        fx: 383.0,
        fy: 383.0,
        cx: 160.0,
        cy: 120.0,
    };

    /// `texture` with a uniform square of half size 35 px at `centre` (moving with the scene).
    fn featureless_target(dx: f32, dy: f32, centre: [f32; 2]) -> Gray {
        let mut g = texture(320, 240, dx, dy, 6);
        for y in 0..240 {
            for x in 0..320 {
                if (x as f32 - centre[0] - dx).abs() < 35.0
                    && (y as f32 - centre[1] - dy).abs() < 35.0
                {
                    g.data[y * 320 + x] = 128.0;
                }
            }
        }
        g
    }

    #[test]
    fn a_zoom_does_not_drag_a_target_whose_points_are_on_one_side() {
        // The view expands by 3 % a frame about the image centre (an approach); the target
        // sits 40 px below the centre and the mask hides everything below it, so every
        // point lies above the target.
        let (w, h) = (320usize, 240usize);
        let centre = [160.0f32, 120.0];
        let zoomed = |s: f32| {
            let base = texture(w, h, 0.0, 0.0, 12);
            let mut out = base.clone();
            for y in 0..h {
                for x in 0..w {
                    let sx = centre[0] + (x as f32 - centre[0]) / s;
                    let sy = centre[1] + (y as f32 - centre[1]) / s;
                    out.data[y * w + x] = base.sample(sx, sy);
                }
            }
            out
        };
        let click = [160.0f32, 160.0];
        let mut mask = vec![0u8; w * h];
        for y in 163..h {
            for x in 0..w {
                mask[y * w + x] = 255;
            }
        }
        let params = TrackerParams {
            scene_points: 0,
            ..TrackerParams::default()
        };
        let mut tracker = PointTracker::new(zoomed(1.0), click, params, 4, Some(&mask), None);
        let mut s = 1.0f32;
        for _ in 0..5 {
            s *= 1.03;
            tracker.update(zoomed(s), Some(&mask), None);
        }
        let expected = [
            centre[0] + (click[0] - centre[0]) * s,
            centre[1] + (click[1] - centre[1]) * s,
        ];
        let t = tracker.target();
        let error = ((t[0] - expected[0]).powi(2) + (t[1] - expected[1]).powi(2)).sqrt();
        assert!(
            error < 1.0,
            "target {t:?}, expected {expected:?}: {error} px off"
        );
    }

    #[test]
    fn a_featureless_target_follows_the_scene_motion() {
        let depth = vec![4000u16; 320 * 240];
        let frame_depth = Depth {
            depth: &depth,
            scale_m: 1e-4,
            camera: TEST_CAMERA,
        };
        let click = [160.0f32, 120.0];
        let run = |scene_points: usize| {
            let params = TrackerParams {
                scene_points,
                ..TrackerParams::default()
            };
            let mut tracker = PointTracker::new(
                featureless_target(0.0, 0.0, click),
                click,
                params,
                3,
                None,
                Some(frame_depth),
            );
            let mut last = None;
            for step in 1..=6 {
                let shift = (step as f32 * 2.0, step as f32 * -1.5);
                last = Some(tracker.update(
                    featureless_target(shift.0, shift.1, click),
                    None,
                    Some(frame_depth),
                ));
            }
            last
        };
        // The points around the click find no texture on the plain square.
        let alone = run(0).expect("update");
        assert!(alone.lost, "{alone:?}");
        let with_scene = run(60).expect("update");
        assert!(
            !with_scene.lost && with_scene.from_scene_motion,
            "{with_scene:?}"
        );
        let (ex, ey) = (click[0] + 12.0, click[1] - 9.0);
        let error =
            ((with_scene.target[0] - ex).powi(2) + (with_scene.target[1] - ey).powi(2)).sqrt();
        assert!(error < 0.5, "{with_scene:?}: {error} px off");
    }

    #[test]
    fn the_tracker_follows_a_moving_target_and_detects_occlusion() {
        let mut tracker = PointTracker::new(
            texture(320, 240, 0.0, 0.0, 2),
            [160.0, 120.0],
            TrackerParams::default(),
            7,
            None,
            None,
        );
        let mut shift = [0.0f32, 0.0];
        for step in 1..=8 {
            shift = [step as f32 * 2.5, step as f32 * -1.5];
            let u = tracker.update(texture(320, 240, shift[0], shift[1], 2), None, None);
            assert!(!u.lost, "step {step}");
            assert!(u.inliers >= 20, "step {step}: {} inliers", u.inliers);
        }
        let t = tracker.target();
        assert!(
            (t[0] - 160.0 - shift[0]).abs() < 0.5 && (t[1] - 120.0 - shift[1]).abs() < 0.5,
            "{t:?}"
        );
        // A flat occluder over the target region: the points fail and the track is lost.
        let mut occluded = texture(320, 240, shift[0], shift[1], 2);
        for y in 60..200 {
            for x in 110..260 {
                occluded.data[y * 320 + x] = 20.0;
            }
        }
        let u = tracker.update(occluded, None, None);
        assert!(u.lost, "{u:?}");
    }
}
