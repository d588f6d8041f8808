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
        let (sw, sh) = (self.width, self.height);
        // Separable: each output row blurs three source rows vertically, then horizontally
        // at the even columns; the borders clamp, as a sample outside the image would.
        let mut column = vec![0.0f32; sw];
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            let cy = 2 * y;
            let (up, down) = (cy.saturating_sub(1), (cy + 1).min(sh - 1));
            let (r0, r1, r2) = (
                &self.data[up * sw..(up + 1) * sw],
                &self.data[cy * sw..(cy + 1) * sw],
                &self.data[down * sw..(down + 1) * sw],
            );
            for (((c, &a), &b), &d) in column.iter_mut().zip(r0).zip(r1).zip(r2) {
                *c = a + 2.0 * b + d;
            }
            for x in 0..w {
                let cx = 2 * x;
                let (left, right) = (cx.saturating_sub(1), (cx + 1).min(sw - 1));
                data.push((column[left] + 2.0 * column[cx] + column[right]) / 16.0);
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
    /// Per level, the summed-area table of its mask ((width + 1) × (height + 1)): whether a
    /// window holds any masked pixel in four lookups.
    mask_sums: Vec<Vec<u32>>,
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
                // Any masked pixel in the 3×3 under the kernel: a horizontal then a vertical OR.
                let mut rows = vec![false; next.width * fh];
                for y in 0..fh {
                    let fine_row = &fine[y * fw..(y + 1) * fw];
                    for x in 0..next.width {
                        let cx = 2 * x;
                        rows[y * next.width + x] = fine_row[cx.saturating_sub(1)]
                            || fine_row[cx]
                            || fine_row[(cx + 1).min(fw - 1)];
                    }
                }
                let mut coarse = vec![false; next.width * next.height];
                for y in 0..next.height {
                    let cy = 2 * y;
                    let (up, down) = (cy.saturating_sub(1), (cy + 1).min(fh - 1));
                    for x in 0..next.width {
                        coarse[y * next.width + x] = rows[up * next.width + x]
                            || rows[cy * next.width + x]
                            || rows[down * next.width + x];
                    }
                }
                masks.push(coarse);
            }
            out.push(next);
        }
        let mask_sums = masks
            .iter()
            .zip(&out)
            .map(|(m, img)| summed_area(m, img.width, img.height))
            .collect();
        Self {
            levels: out,
            masks,
            mask_sums,
        }
    }

    /// Whether any pixel of `level` in columns `x0..=x1` and rows `y0..=y1` (clamped to the
    /// image) is masked.
    fn any_masked(&self, level: usize, (x0, y0): (isize, isize), (x1, y1): (isize, isize)) -> bool {
        let Some(sums) = self.mask_sums.get(level) else {
            return false;
        };
        let img = &self.levels[level];
        let (w, h) = (img.width as isize, img.height as isize);
        let (x0, y0) = (x0.clamp(0, w - 1) as usize, y0.clamp(0, h - 1) as usize);
        let (x1, y1) = (
            x1.clamp(0, w - 1) as usize + 1,
            y1.clamp(0, h - 1) as usize + 1,
        );
        let stride = img.width + 1;
        let at = |x: usize, y: usize| sums[y * stride + x] as i64;
        at(x1, y1) - at(x0, y1) - at(x1, y0) + at(x0, y0) > 0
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

/// The summed-area table of a `w × h` mask, with a zero first row and column.
fn summed_area(mask: &[bool], w: usize, h: usize) -> Vec<u32> {
    let stride = w + 1;
    let mut sums = vec![0u32; stride * (h + 1)];
    for y in 0..h {
        let mut row = 0u32;
        for x in 0..w {
            row += mask[y * w + x] as u32;
            sums[(y + 1) * stride + x + 1] = sums[y * stride + x + 1] + row;
        }
    }
    sums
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

/// A window's pixels at one sub-pixel offset: every pixel of a (2·half + 1)² window around
/// (x, y) shares the bilinear weights of (x, y), so sampling the window is a weighted sum of
/// four integer-indexed rows, with no per-pixel clamping or rounding.
#[derive(Clone, Copy)]
struct GridSample {
    /// The integer pixel at the window's top-left tap.
    x0: usize,
    y0: usize,
    /// The shared fractional offset.
    fx: f32,
    fy: f32,
}

impl GridSample {
    /// The grid whose tap (0, 0) is at (x, y), when taps up to `span` pixels right and down
    /// (and their right/lower neighbours) lie inside `img`; `None` near the border.
    fn new(img: &Gray, x: f32, y: f32, span: usize) -> Option<Self> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (xf, yf) = (x.floor(), y.floor());
        let (x0, y0) = (xf as usize, yf as usize);
        if x0 + span + 1 >= img.width || y0 + span + 1 >= img.height {
            return None;
        }
        Some(Self {
            x0,
            y0,
            fx: x - xf,
            fy: y - yf,
        })
    }

    /// The sample at tap (i, j), computed as [`Gray::sample`] does.
    #[inline]
    fn at(&self, img: &Gray, i: usize, j: usize) -> f32 {
        let k = (self.y0 + j) * img.width + self.x0 + i;
        let (a, b) = (img.data[k], img.data[k + 1]);
        let (c, d) = (img.data[k + img.width], img.data[k + img.width + 1]);
        let top = a * (1.0 - self.fx) + b * self.fx;
        let bottom = c * (1.0 - self.fx) + d * self.fx;
        top * (1.0 - self.fy) + bottom * self.fy
    }
}

/// A window template at one level: per unmasked pixel its offset, intensity and gradient.
#[derive(Default)]
struct Template {
    taps: Vec<(f32, f32, f32, f32, f32)>,
    /// The same taps' offsets as integers (for the grid path).
    offsets: Vec<(usize, usize)>,
    patch: Vec<f32>,
}

thread_local! {
    static TEMPLATE: std::cell::RefCell<Template> = std::cell::RefCell::new(Template::default());
}

/// Tracks `p` (full-resolution pixels) from `from` to `to`, starting the search at `guess`
/// (where `p` is expected in `to`; `p` itself without a prior); `None` if it fails.
pub fn track_point(
    from: &Pyramid,
    to: &Pyramid,
    p: [f32; 2],
    guess: [f32; 2],
    params: &LkParams,
) -> Option<[f32; 2]> {
    TEMPLATE.with(|t| match t.try_borrow_mut() {
        Ok(mut template) => track_point_with(from, to, p, guess, params, &mut template),
        Err(_) => track_point_with(from, to, p, guess, params, &mut Template::default()),
    })
}

fn track_point_with(
    from: &Pyramid,
    to: &Pyramid,
    p: [f32; 2],
    initial: [f32; 2],
    params: &LkParams,
    scratch: &mut Template,
) -> Option<[f32; 2]> {
    let levels = from.levels.len().min(to.levels.len());
    // The displacement so far, in the current level's pixels.
    let top = (1usize << levels.saturating_sub(1)) as f32;
    let mut guess = [(initial[0] - p[0]) / top, (initial[1] - p[1]) / top];
    let hw = params.half_window as isize;
    let side = 2 * params.half_window + 1;
    let n = (side * side) as f32;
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
        scratch.taps.clear();
        scratch.offsets.clear();
        // The window and a one-pixel border (for the central differences), interpolated once.
        let corner = (px - hw as f32 - 1.0, py - hw as f32 - 1.0);
        let patch = GridSample::new(i0, corner.0, corner.1, side + 1);
        if let Some(g) = patch {
            let pw = side + 2;
            scratch.patch.clear();
            for j in 0..pw {
                for i in 0..pw {
                    scratch.patch.push(g.at(i0, i, j));
                }
            }
        }
        let (cx, cy) = (px.round() as isize, py.round() as isize);
        let window_masked = from.any_masked(level, (cx - hw, cy - hw), (cx + hw, cy + hw));
        for dy in -hw..=hw {
            for dx in -hw..=hw {
                let (x, y) = (px + dx as f32, py + dy as f32);
                if window_masked && from.masked(level, x, y) {
                    continue;
                }
                let (t, ix, iy) = match patch {
                    Some(_) => {
                        let pw = side + 2;
                        let (i, j) = ((dx + hw + 1) as usize, (dy + hw + 1) as usize);
                        let at = |i: usize, j: usize| scratch.patch[j * pw + i];
                        (
                            at(i, j),
                            0.5 * (at(i + 1, j) - at(i - 1, j)),
                            0.5 * (at(i, j + 1) - at(i, j - 1)),
                        )
                    }
                    None => (
                        i0.sample(x, y),
                        0.5 * (i0.sample(x + 1.0, y) - i0.sample(x - 1.0, y)),
                        0.5 * (i0.sample(x, y + 1.0) - i0.sample(x, y - 1.0)),
                    ),
                };
                gxx += ix * ix;
                gxy += ix * iy;
                gyy += iy * iy;
                scratch.taps.push((dx as f32, dy as f32, t, ix, iy));
                scratch
                    .offsets
                    .push(((dx + hw) as usize, (dy + hw) as usize));
            }
        }
        let template = &scratch.taps;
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
            let (sx, sy) = (px + guess[0] + v[0], py + guess[1] + v[1]);
            let grid = GridSample::new(i1, sx - hw as f32, sy - hw as f32, side - 1);
            match grid {
                // Inside the image: shared weights, and the mask looked up at the rounded
                // window origin plus the tap's offset.
                Some(g) => {
                    let (rx, ry) = ((sx.round() as isize) - hw, (sy.round() as isize) - hw);
                    let last = side as isize - 1;
                    let masks = to
                        .masks
                        .get(level)
                        .filter(|_| to.any_masked(level, (rx, ry), (rx + last, ry + last)));
                    match masks {
                        // No masked pixel under the window (the common case): two
                        // independent sums, so consecutive taps overlap.
                        None => {
                            let (mut bx1, mut by1) = (0.0f32, 0.0f32);
                            let mut pairs = template
                                .chunks_exact(2)
                                .zip(scratch.offsets.chunks_exact(2));
                            for (taps, offsets) in &mut pairs {
                                let (a, b) = (taps[0], taps[1]);
                                let da = a.2 - g.at(i1, offsets[0].0, offsets[0].1);
                                let db = b.2 - g.at(i1, offsets[1].0, offsets[1].1);
                                bx += da * a.3;
                                by += da * a.4;
                                bx1 += db * b.3;
                                by1 += db * b.4;
                            }
                            if let (Some(t), Some(&(i, j))) = (
                                template.chunks_exact(2).remainder().first(),
                                scratch.offsets.chunks_exact(2).remainder().first(),
                            ) {
                                let d = t.2 - g.at(i1, i, j);
                                bx += d * t.3;
                                by += d * t.4;
                            }
                            bx += bx1;
                            by += by1;
                        }
                        // Shared weights, and the mask looked up at the rounded window
                        // origin plus the tap's offset.
                        Some(m) => {
                            for (&(_, _, t, ix, iy), &(i, j)) in
                                template.iter().zip(&scratch.offsets)
                            {
                                let (mx, my) = (rx + i as isize, ry + j as isize);
                                let (mx, my) = (
                                    mx.clamp(0, i1.width as isize - 1) as usize,
                                    my.clamp(0, i1.height as isize - 1) as usize,
                                );
                                if m[my * i1.width + mx] {
                                    continue;
                                }
                                let diff = t - g.at(i1, i, j);
                                bx += diff * ix;
                                by += diff * iy;
                            }
                        }
                    }
                }
                None => {
                    for &(dx, dy, t, ix, iy) in template {
                        let x = px + dx + guess[0] + v[0];
                        let y = py + dy + guess[1] + v[1];
                        if to.masked(level, x, y) {
                            continue;
                        }
                        let diff = t - i1.sample(x, y);
                        bx += diff * ix;
                        by += diff * iy;
                    }
                }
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

/// Tracks forward from `guess` and back again; keeps the point if it returns within
/// `max_fb_error`.
pub fn track_point_checked(
    from: &Pyramid,
    to: &Pyramid,
    p: [f32; 2],
    guess: [f32; 2],
    params: &LkParams,
) -> Option<[f32; 2]> {
    let q = track_point(from, to, p, guess, params)?;
    let back = track_point(to, from, q, p, params)?;
    let err = ((back[0] - p[0]).powi(2) + (back[1] - p[1]).powi(2)).sqrt();
    (err <= params.max_fb_error).then_some(q)
}

/// Shi–Tomasi score of the window around `p`: the smaller eigenvalue of the structure tensor
/// per window pixel. Points with more texture track better.
pub fn corner_score(img: &Gray, p: [f32; 2], half_window: usize) -> f32 {
    let hw = half_window as isize;
    let side = 2 * half_window + 1;
    let (mut gxx, mut gxy, mut gyy) = (0.0f32, 0.0f32, 0.0f32);
    let mut add = |ix: f32, iy: f32| {
        gxx += ix * ix;
        gxy += ix * iy;
        gyy += iy * iy;
    };
    let corner = (p[0] - hw as f32 - 1.0, p[1] - hw as f32 - 1.0);
    match GridSample::new(img, corner.0, corner.1, side + 1) {
        // Inside the image: the window and its border interpolated once, shared weights.
        Some(g) => {
            let pw = side + 2;
            let patch: Vec<f32> = (0..pw * pw).map(|k| g.at(img, k % pw, k / pw)).collect();
            for j in 1..=side {
                for i in 1..=side {
                    let at = |i: usize, j: usize| patch[j * pw + i];
                    add(
                        0.5 * (at(i + 1, j) - at(i - 1, j)),
                        0.5 * (at(i, j + 1) - at(i, j - 1)),
                    );
                }
            }
        }
        None => {
            for dy in -hw..=hw {
                for dx in -hw..=hw {
                    let (x, y) = (p[0] + dx as f32, p[1] + dy as f32);
                    add(
                        0.5 * (img.sample(x + 1.0, y) - img.sample(x - 1.0, y)),
                        0.5 * (img.sample(x, y + 1.0) - img.sample(x, y - 1.0)),
                    );
                }
            }
        }
    }
    let n = ((2 * hw + 1) * (2 * hw + 1)) as f32;
    0.5 * (gxx + gyy - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt()) / n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(w: usize, h: usize) -> Gray {
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                128.0 + 60.0 * (0.31 * x).sin() * (0.17 * y + 0.4 * (0.05 * x).cos()).cos()
            })
            .collect();
        Gray {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn the_shared_weight_grid_samples_what_bilinear_sampling_does() {
        let img = texture(64, 48);
        for (x, y) in [(3.25f32, 4.5f32), (10.0, 10.0), (20.9, 30.01), (40.5, 2.75)] {
            let g = GridSample::new(&img, x, y, 15).expect("inside the image");
            for j in 0..15 {
                for i in 0..15 {
                    let (a, b) = (g.at(&img, i, j), img.sample(x + i as f32, y + j as f32));
                    assert!((a - b).abs() < 1e-3, "({x}, {y}) + ({i}, {j}): {a} vs {b}");
                }
            }
        }
        assert!(
            GridSample::new(&img, 50.0, 10.0, 15).is_none(),
            "runs off the right edge"
        );
        assert!(
            GridSample::new(&img, -0.5, 10.0, 15).is_none(),
            "starts left of the image"
        );
    }

    #[test]
    fn the_corner_score_is_the_same_inside_and_at_the_border() {
        // The grid path (inside) and the clamped path (at the border) agree where both apply.
        let img = texture(64, 48);
        let hw = 7;
        for p in [[20.3f32, 20.7f32], [30.0, 25.5]] {
            let fast = corner_score(&img, p, hw);
            let (mut gxx, mut gxy, mut gyy) = (0.0f32, 0.0f32, 0.0f32);
            for dy in -7..=7 {
                for dx in -7..=7 {
                    let (x, y) = (p[0] + dx as f32, p[1] + dy as f32);
                    let ix = 0.5 * (img.sample(x + 1.0, y) - img.sample(x - 1.0, y));
                    let iy = 0.5 * (img.sample(x, y + 1.0) - img.sample(x, y - 1.0));
                    gxx += ix * ix;
                    gxy += ix * iy;
                    gyy += iy * iy;
                }
            }
            let slow = 0.5 * (gxx + gyy - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt()) / 225.0;
            assert!(
                (fast - slow).abs() <= 1e-3 * slow.abs().max(1.0),
                "{fast} vs {slow}"
            );
        }
    }

    #[test]
    fn the_separable_downsample_is_the_3x3_binomial_blur() {
        let img = texture(40, 30);
        let half = img.downsample();
        assert_eq!((half.width, half.height), (20, 15));
        for (x, y) in [(0usize, 0usize), (5, 7), (19, 14), (10, 0)] {
            let mut acc = 0.0;
            for (dy, wy) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
                for (dx, wx) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
                    let xx = (2 * x as isize + dx).clamp(0, 39) as usize;
                    let yy = (2 * y as isize + dy).clamp(0, 29) as usize;
                    acc += wx * wy * img.at(xx, yy);
                }
            }
            let expected = acc / 16.0;
            assert!((half.at(x, y) - expected).abs() < 1e-3, "({x}, {y})");
        }
    }

    #[test]
    fn the_summed_area_table_finds_exactly_the_windows_with_a_masked_pixel() {
        let (w, h) = (64usize, 48usize);
        let mask: Vec<u8> = (0..w * h)
            .map(|i| {
                if (i * 2_654_435_761usize).is_multiple_of(97) {
                    255
                } else {
                    0
                }
            })
            .collect();
        let pyramid = Pyramid::with_mask(texture(w, h), Some(&mask), 3);
        for level in 0..pyramid.levels.len() {
            let img = &pyramid.levels[level];
            let m = &pyramid.masks[level];
            for (x0, y0, x1, y1) in [
                (-3isize, -2isize, 4isize, 5isize),
                (10, 10, 24, 24),
                (20, 5, 20, 5),
                (30, 20, 80, 60),
            ] {
                // Taps outside the image count as the border pixel they clamp to, as
                // `Pyramid::masked` reads them.
                let mut brute = false;
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let xx = x.clamp(0, img.width as isize - 1) as usize;
                        let yy = y.clamp(0, img.height as isize - 1) as usize;
                        brute |= m[yy * img.width + xx];
                    }
                }
                assert_eq!(
                    pyramid.any_masked(level, (x0, y0), (x1, y1)),
                    brute,
                    "level {level} ({x0}, {y0})–({x1}, {y1})"
                );
            }
        }
    }
}
