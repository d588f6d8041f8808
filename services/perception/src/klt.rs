//! Pyramidal Lucas–Kanade point tracking (Bouguet's formulation) with a forward–backward
//! check. Hand-written: the Rust crates that offer optical flow either track dense flow only
//! or pull in OpenCV; this is ~200 lines over plain `f32` images.

/// A single-channel `f32` image.
#[derive(Clone, Debug)]
pub struct Gray {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Intensities, row-major.
    pub data: Vec<f32>,
}

impl Gray {
    /// Luma of an interleaved RGB8 image.
    pub fn from_rgb(rgb: &[u8], width: usize, height: usize) -> Self {
        let data = rgb
            .chunks_exact(3)
            .take(width * height)
            .map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32)
            .collect();
        Self {
            width,
            height,
            data,
        }
    }

    fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample with edge clamping.
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let x = x.clamp(0.0, (self.width - 1) as f32);
        let y = y.clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let top = self.at(x0, y0) * (1.0 - fx) + self.at(x1, y0) * fx;
        let bottom = self.at(x0, y1) * (1.0 - fx) + self.at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// Half-resolution image after a [1 2 1]/4 blur in each direction.
    pub fn downsample(&self) -> Self {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let mut data = Vec::with_capacity(w * h);
        let px = |x: isize, y: isize| {
            let x = x.clamp(0, self.width as isize - 1) as usize;
            let y = y.clamp(0, self.height as isize - 1) as usize;
            self.at(x, y)
        };
        for y in 0..h as isize {
            for x in 0..w as isize {
                let (cx, cy) = (2 * x, 2 * y);
                let mut acc = 0.0;
                for (dy, wy) in [(-1, 1.0), (0, 2.0), (1, 1.0)] {
                    for (dx, wx) in [(-1, 1.0), (0, 2.0), (1, 1.0)] {
                        acc += wx * wy * px(cx + dx, cy + dy);
                    }
                }
                data.push(acc / 16.0);
            }
        }
        Self {
            width: w,
            height: h,
            data,
        }
    }
}

/// An image pyramid, level 0 at full resolution, with an optional mask pyramid of pixels
/// that must not take part in tracking (the gripper).
#[derive(Clone, Debug)]
pub struct Pyramid {
    /// The levels, full resolution first.
    pub levels: Vec<Gray>,
    /// Per level, `true` where the pixel is masked; empty when no mask was given.
    masks: Vec<Vec<bool>>,
}

impl Pyramid {
    /// A pyramid of `levels` levels over `base`.
    pub fn new(base: Gray, levels: usize) -> Self {
        Self::with_mask(base, None, levels)
    }

    /// A pyramid whose `mask` (non-zero = masked, row-major like `base`) is carried to every
    /// level: a coarse pixel is masked when any pixel under its blur kernel is, so no
    /// masked intensity leaks into the windows at coarse levels.
    pub fn with_mask(base: Gray, mask: Option<&[u8]>, levels: usize) -> Self {
        let mut masks = Vec::new();
        if let Some(m) = mask.filter(|m| m.len() == base.width * base.height) {
            masks.push(m.iter().map(|&x| x > 0).collect::<Vec<bool>>());
        }
        let mut out = vec![base];
        while out.len() < levels.max(1) {
            let next = match out.last() {
                Some(last) if last.width >= 16 && last.height >= 16 => last.downsample(),
                _ => break,
            };
            if let Some(fine) = masks.last() {
                let (fw, fh) = (out[out.len() - 1].width, out[out.len() - 1].height);
                let mut coarse = vec![false; next.width * next.height];
                for y in 0..next.height {
                    for x in 0..next.width {
                        let (cx, cy) = (2 * x, 2 * y);
                        coarse[y * next.width + x] = (cy.saturating_sub(1)..=(cy + 1).min(fh - 1))
                            .any(|yy| {
                                (cx.saturating_sub(1)..=(cx + 1).min(fw - 1))
                                    .any(|xx| fine[yy * fw + xx])
                            });
                    }
                }
                masks.push(coarse);
            }
            out.push(next);
        }
        Self { levels: out, masks }
    }

    /// Whether the pixel nearest (x, y) of `level` is masked.
    fn masked(&self, level: usize, x: f32, y: f32) -> bool {
        let Some(m) = self.masks.get(level) else {
            return false;
        };
        let img = &self.levels[level];
        let xi = (x.round().max(0.0) as usize).min(img.width - 1);
        let yi = (y.round().max(0.0) as usize).min(img.height - 1);
        m[yi * img.width + xi]
    }
}

/// Tracking parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LkParams {
    /// Half window size (pixels): the window is (2·half + 1)².
    pub half_window: usize,
    /// Pyramid levels.
    pub levels: usize,
    /// Iterations per level.
    pub iterations: usize,
    /// Stop iterating when the update is below this (pixels).
    pub epsilon: f32,
    /// Forward–backward error above which a point is rejected (pixels).
    pub max_fb_error: f32,
    /// Minimum eigenvalue of the structure tensor per window pixel (texture-less windows fail).
    pub min_eigen: f32,
    /// Minimum ratio of the structure tensor's eigenvalues at full resolution: a window on a
    /// straight edge (a plain paddle's or spine's side) fixes the motion across the edge only
    /// and lets the motion along it slide, so it is rejected.
    pub min_eigen_ratio: f32,
}

impl Default for LkParams {
    fn default() -> Self {
        Self {
            half_window: 7,
            levels: 4,
            iterations: 20,
            epsilon: 0.01,
            max_fb_error: 1.0,
            min_eigen: 1e-2,
            min_eigen_ratio: 0.05,
        }
    }
}

/// Tracks `p` (full-resolution pixels) from `from` to `to`; `None` if it fails.
pub fn track_point(
    from: &Pyramid,
    to: &Pyramid,
    p: [f32; 2],
    params: &LkParams,
) -> Option<[f32; 2]> {
    let levels = from.levels.len().min(to.levels.len());
    let mut guess = [0.0f32; 2];
    let hw = params.half_window as isize;
    let n = ((2 * hw + 1) * (2 * hw + 1)) as f32;
    for level in (0..levels).rev() {
        let scale = (1 << level) as f32;
        let i0 = &from.levels[level];
        let i1 = &to.levels[level];
        let (px, py) = (p[0] / scale, p[1] / scale);
        if px < 1.0 || py < 1.0 || px > (i0.width - 2) as f32 || py > (i0.height - 2) as f32 {
            return None;
        }
        // Template gradients and the structure tensor at this level, over the window's
        // unmasked pixels only: the gripper stays put in the image while the scene moves, so
        // a window that sees both would be dragged towards zero motion.
        let mut gxx = 0.0;
        let mut gxy = 0.0;
        let mut gyy = 0.0;
        let mut template = Vec::with_capacity(n as usize);
        for dy in -hw..=hw {
            for dx in -hw..=hw {
                let (x, y) = (px + dx as f32, py + dy as f32);
                if from.masked(level, x, y) {
                    continue;
                }
                let ix = 0.5 * (i0.sample(x + 1.0, y) - i0.sample(x - 1.0, y));
                let iy = 0.5 * (i0.sample(x, y + 1.0) - i0.sample(x, y - 1.0));
                gxx += ix * ix;
                gxy += ix * iy;
                gyy += iy * iy;
                template.push((dx as f32, dy as f32, i0.sample(x, y), ix, iy));
            }
        }
        // At least half the window must be unmasked.
        if (template.len() as f32) < 0.5 * n {
            return None;
        }
        let n = template.len() as f32;
        let det = gxx * gyy - gxy * gxy;
        let trace = gxx + gyy;
        let min_eigen = 0.5 * (trace - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt());
        let max_eigen = trace - min_eigen;
        if det.abs() < 1e-9
            || min_eigen / n < params.min_eigen
            || (level == 0 && min_eigen < params.min_eigen_ratio * max_eigen)
        {
            return None;
        }
        let mut v = [0.0f32; 2];
        for _ in 0..params.iterations {
            let mut bx = 0.0;
            let mut by = 0.0;
            for &(dx, dy, t, ix, iy) in &template {
                let x = px + dx + guess[0] + v[0];
                let y = py + dy + guess[1] + v[1];
                if to.masked(level, x, y) {
                    continue;
                }
                let diff = t - i1.sample(x, y);
                bx += diff * ix;
                by += diff * iy;
            }
            let ux = (gyy * bx - gxy * by) / det;
            let uy = (gxx * by - gxy * bx) / det;
            v[0] += ux;
            v[1] += uy;
            if ux * ux + uy * uy < params.epsilon * params.epsilon {
                break;
            }
        }
        guess = [guess[0] + v[0], guess[1] + v[1]];
        if level > 0 {
            guess = [2.0 * guess[0], 2.0 * guess[1]];
        }
    }
    let q = [p[0] + guess[0], p[1] + guess[1]];
    let (w, h) = (to.levels[0].width as f32, to.levels[0].height as f32);
    if !(q[0].is_finite() && q[1].is_finite())
        || q[0] < 0.0
        || q[1] < 0.0
        || q[0] > w - 1.0
        || q[1] > h - 1.0
    {
        return None;
    }
    Some(q)
}

/// Tracks forward and back again; keeps the point if it returns within `max_fb_error`.
pub fn track_point_checked(
    from: &Pyramid,
    to: &Pyramid,
    p: [f32; 2],
    params: &LkParams,
) -> Option<[f32; 2]> {
    let q = track_point(from, to, p, params)?;
    let back = track_point(to, from, q, params)?;
    let err = ((back[0] - p[0]).powi(2) + (back[1] - p[1]).powi(2)).sqrt();
    (err <= params.max_fb_error).then_some(q)
}

/// Shi–Tomasi score of the window around `p`: the smaller eigenvalue of the structure tensor
/// per window pixel. Points with more texture track better.
pub fn corner_score(img: &Gray, p: [f32; 2], half_window: usize) -> f32 {
    let hw = half_window as isize;
    let (mut gxx, mut gxy, mut gyy) = (0.0f32, 0.0f32, 0.0f32);
    for dy in -hw..=hw {
        for dx in -hw..=hw {
            let (x, y) = (p[0] + dx as f32, p[1] + dy as f32);
            let ix = 0.5 * (img.sample(x + 1.0, y) - img.sample(x - 1.0, y));
            let iy = 0.5 * (img.sample(x, y + 1.0) - img.sample(x, y - 1.0));
            gxx += ix * ix;
            gxy += ix * iy;
            gyy += iy * iy;
        }
    }
    let n = ((2 * hw + 1) * (2 * hw + 1)) as f32;
    0.5 * (gxx + gyy - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt()) / n
}
