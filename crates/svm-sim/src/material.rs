//! Procedural materials: wood, paint, metal, plastic, evaluated in each solid's own frame so
//! the texture moves with the object.

use bytemuck::cast;
use serde::{Deserialize, Serialize};
use wide::{f32x4, i32x4, u32x4};

/// Material families the scene spec can name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MaterialKind {
    /// Wood grain.
    Wood,
    /// Painted, matt.
    Paint,
    /// Brushed metal.
    Metal,
    /// Plastic, slightly glossy.
    Plastic,
    /// Matte dark plastic and rubber of the SG3 gripper.
    Gripper,
}

/// A material instance: kind, base colour (linear RGB in 0..1), a second colour (wood grain),
/// and a texture scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Material {
    /// What it looks like.
    pub kind: MaterialKind,
    /// Its main colour (linear RGB).
    pub base: [f32; 3],
    /// Its second colour (grain, speckle).
    pub accent: [f32; 3],
    /// Spatial frequency of the pattern (1/m).
    pub frequency: f32,
    /// Hash seed so two pieces of the same wood differ.
    pub seed: u32,
}

impl Material {
    /// Albedo (linear RGB) at `p` in the solid frame, and the specular strength and exponent.
    /// Only wood's large-scale pattern uses interpolated noise; fine grain is one hash per
    /// cell, which keeps shading within the frame budget.
    #[inline]
    pub fn albedo(&self, p: [f32; 3]) -> ([f32; 3], f32, i32) {
        match self.kind {
            MaterialKind::Wood => {
                // Growth rings around an axis along x, perturbed by noise: the classic wood model.
                let q = [p[0] * 3.0, p[1] * self.frequency, p[2] * self.frequency];
                let offset = (self.seed & 0xffff) as f32;
                let warp = table_noise(p[0] * 8.0 + offset, (p[1] + 0.7 * p[2]) * 40.0);
                let r = (q[1] * q[1] + q[2] * q[2]).sqrt() + 2.5 * warp;
                let ring = (r * 6.0).fract();
                let t = smoothstep(0.0, 0.65, ring) * (1.0 - smoothstep(0.75, 1.0, ring));
                let fibre = cell_noise([p[0] * 60.0, p[1] * 900.0, p[2] * 900.0], self.seed ^ 7);
                let t = (0.75 * t + 0.25 * fibre).clamp(0.0, 1.0);
                (mix(self.accent, self.base, t), 0.08, 12)
            }
            MaterialKind::Paint => {
                let n = cell_noise(
                    [
                        p[0] * self.frequency,
                        p[1] * self.frequency,
                        p[2] * self.frequency,
                    ],
                    self.seed,
                );
                (scale(self.base, 0.96 + 0.08 * n), 0.12, 20)
            }
            MaterialKind::Metal => {
                // Brushed along x.
                let n = cell_noise([p[0] * 20.0, p[1] * 1500.0, p[2] * 1500.0], self.seed);
                (scale(self.base, 0.85 + 0.3 * n), 0.9, 40)
            }
            MaterialKind::Plastic => {
                let n = cell_noise([p[0] * 300.0, p[1] * 300.0, p[2] * 300.0], self.seed);
                (scale(self.base, 0.97 + 0.06 * n), 0.35, 30)
            }
            MaterialKind::Gripper => {
                let n = cell_noise([p[0] * 400.0, p[1] * 400.0, p[2] * 400.0], self.seed);
                (scale(self.base, 0.9 + 0.2 * n), 0.25, 16)
            }
        }
    }
}

/// Four points' albedo, lane by lane what [`Material::albedo`] gives (the same formulas in
/// SIMD), with the specular strength and exponent that do not vary over a material.
pub type Albedo4 = ([f32x4; 3], f32, i32);

impl Material {
    /// [`Material::albedo`] at four points of this material at once.
    #[inline]
    pub fn albedo4(&self, p: [f32x4; 3]) -> Albedo4 {
        let splat3 = |c: [f32; 3]| c.map(f32x4::splat);
        let scaled = |c: [f32; 3], s: f32x4| splat3(c).map(|c| c * s);
        match self.kind {
            MaterialKind::Wood => {
                let q = [p[0] * 3.0, p[1] * self.frequency, p[2] * self.frequency];
                let offset = (self.seed & 0xffff) as f32;
                let warp = table_noise4(p[0] * 8.0 + offset, (p[1] + p[2] * 0.7) * 40.0);
                let r = (q[1] * q[1] + q[2] * q[2]).sqrt() + warp * 2.5;
                let rings = r * 6.0;
                // `fract` is x - trunc(x); r is never negative, so floor is trunc.
                let ring = rings - rings.floor();
                let t = smoothstep4(0.0, 0.65, ring) * (f32x4::ONE - smoothstep4(0.75, 1.0, ring));
                let fibre = cell_noise4([p[0] * 60.0, p[1] * 900.0, p[2] * 900.0], self.seed ^ 7);
                let t = (t * 0.75 + fibre * 0.25).max(f32x4::ZERO).min(f32x4::ONE);
                let (a, b) = (splat3(self.accent), splat3(self.base));
                ([0, 1, 2].map(|c| a[c] + (b[c] - a[c]) * t), 0.08, 12)
            }
            MaterialKind::Paint => {
                let f = self.frequency;
                let n = cell_noise4([p[0] * f, p[1] * f, p[2] * f], self.seed);
                (scaled(self.base, n * 0.08 + 0.96), 0.12, 20)
            }
            MaterialKind::Metal => {
                let n = cell_noise4([p[0] * 20.0, p[1] * 1500.0, p[2] * 1500.0], self.seed);
                (scaled(self.base, n * 0.3 + 0.85), 0.9, 40)
            }
            MaterialKind::Plastic => {
                let n = cell_noise4([p[0] * 300.0, p[1] * 300.0, p[2] * 300.0], self.seed);
                (scaled(self.base, n * 0.06 + 0.97), 0.35, 30)
            }
            MaterialKind::Gripper => {
                let n = cell_noise4([p[0] * 400.0, p[1] * 400.0, p[2] * 400.0], self.seed);
                (scaled(self.base, n * 0.2 + 0.9), 0.25, 16)
            }
        }
    }
}

#[inline]
fn smoothstep4(e0: f32, e1: f32, x: f32x4) -> f32x4 {
    let t = ((x - e0) * (e1 - e0).recip())
        .max(f32x4::ZERO)
        .min(f32x4::ONE);
    t * t * (f32x4::splat(3.0) - t * 2.0)
}

/// [`cell_noise`] on four points.
#[inline]
fn cell_noise4(p: [f32x4; 3], seed: u32) -> f32x4 {
    let cell = |v: f32x4| -> u32x4 { cast(v.floor().trunc_int()) };
    let h = hash32x4(
        (cell(p[0]) * u32x4::splat(0x8da6_b343))
            ^ (cell(p[1]) * u32x4::splat(0xd816_3841))
            ^ (cell(p[2]) * u32x4::splat(0xcb1a_b31f))
            ^ u32x4::splat(seed),
    );
    unit_of_top24(h)
}

/// `(h >> 8) / 2^24` per lane: a 24-bit uniform in [0, 1).
#[inline]
fn unit_of_top24(h: u32x4) -> f32x4 {
    let top: i32x4 = cast(h >> 8u32);
    f32x4::from_i32x4(top) * (1.0 / (1u32 << 24) as f32)
}

/// [`hash32`] on each lane.
#[inline]
pub fn hash32x4(mut x: u32x4) -> u32x4 {
    x ^= x >> 16u32;
    x = x * u32x4::splat(0x7feb_352d);
    x ^= x >> 15u32;
    x = x * u32x4::splat(0x846c_a68b);
    x ^= x >> 16u32;
    x
}

/// [`table_noise`] at four points: the interpolation in SIMD, the table read per lane.
#[inline]
fn table_noise4(u: f32x4, v: f32x4) -> f32x4 {
    let table = noise_table();
    let (fu, fv) = (u.floor(), v.floor());
    let (tu, tv) = (u - fu, v - fv);
    let three = f32x4::splat(3.0);
    let (su, sv) = (tu * tu * (three - tu * 2.0), tv * tv * (three - tv * 2.0));
    // The table wraps at 256 = a power of two: `& 255` is `rem_euclid` in two's complement.
    let x0 = (fu.trunc_int() & i32x4::splat(255)).to_array();
    let y0 = (fv.trunc_int() & i32x4::splat(255)).to_array();
    let mut corners = [[0.0f32; 4]; 4];
    for i in 0..4 {
        let (x0, y0) = (x0[i] as usize, y0[i] as usize);
        let (x1, y1) = ((x0 + 1) % NOISE_N, (y0 + 1) % NOISE_N);
        corners[0][i] = table[y0 * NOISE_N + x0];
        corners[1][i] = table[y0 * NOISE_N + x1];
        corners[2][i] = table[y1 * NOISE_N + x0];
        corners[3][i] = table[y1 * NOISE_N + x1];
    }
    let [c00, c10, c01, c11] = corners.map(f32x4::from);
    let a = c00 + (c10 - c00) * su;
    let b = c01 + (c11 - c01) * su;
    a + (b - a) * sv
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline]
fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    // A product by the reciprocal: with constant edges it folds, where a division would not.
    let t = ((x - e0) * (e1 - e0).recip()).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A 32-bit integer hash (lowbias32 by Chris Wellons).
#[inline]
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

#[inline]
fn lattice(ix: i32, iy: i32, iz: i32, seed: u32) -> f32 {
    let h = hash32(
        (ix as u32).wrapping_mul(0x8da6_b343)
            ^ (iy as u32).wrapping_mul(0xd816_3841)
            ^ (iz as u32).wrapping_mul(0xcb1a_b31f)
            ^ seed,
    );
    (h >> 8) as f32 / (1u32 << 24) as f32
}

const NOISE_N: usize = 256;

/// The 256×256 table of [`table_noise`], which wraps.
fn noise_table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..NOISE_N * NOISE_N)
            .map(|i| (hash32(i as u32 ^ 0xa511_e9b3) >> 8) as f32 / (1u32 << 24) as f32)
            .collect()
    })
}

/// Bilinear value noise in [0, 1) from a 256×256 table that wraps: a fraction of the cost of
/// hashing eight lattice points, for the large-scale wood pattern.
#[inline]
pub fn table_noise(u: f32, v: f32) -> f32 {
    let table = noise_table();
    let (fu, fv) = (u.floor(), v.floor());
    let (tu, tv) = (u - fu, v - fv);
    let (su, sv) = (tu * tu * (3.0 - 2.0 * tu), tv * tv * (3.0 - 2.0 * tv));
    let x0 = (fu as i64).rem_euclid(NOISE_N as i64) as usize;
    let y0 = (fv as i64).rem_euclid(NOISE_N as i64) as usize;
    let (x1, y1) = ((x0 + 1) % NOISE_N, (y0 + 1) % NOISE_N);
    let at = |x: usize, y: usize| table[y * NOISE_N + x];
    let a = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * su;
    let b = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * su;
    a + (b - a) * sv
}

/// One hash per unit cell, in [0, 1): fine grain without interpolation.
#[inline]
pub fn cell_noise(p: [f32; 3], seed: u32) -> f32 {
    lattice(
        p[0].floor() as i32,
        p[1].floor() as i32,
        p[2].floor() as i32,
        seed,
    )
}

/// Trilinear value noise in [0, 1).
pub fn value_noise(p: [f32; 3], seed: u32) -> f32 {
    let f = [p[0].floor(), p[1].floor(), p[2].floor()];
    let (ix, iy, iz) = (f[0] as i32, f[1] as i32, f[2] as i32);
    let t = [p[0] - f[0], p[1] - f[1], p[2] - f[2]];
    let s = t.map(|x| x * x * (3.0 - 2.0 * x));
    let mut acc = 0.0;
    for (dz, wz) in [(0, 1.0 - s[2]), (1, s[2])] {
        for (dy, wy) in [(0, 1.0 - s[1]), (1, s[1])] {
            for (dx, wx) in [(0, 1.0 - s[0]), (1, s[0])] {
                acc += wx * wy * wz * lattice(ix + dx, iy + dy, iz + dz, seed);
            }
        }
    }
    acc
}

/// Named colour palettes the generator draws from (linear RGB).
pub mod palette {
    /// Wood colours: base and grain.
    pub const WOOD: [([f32; 3], [f32; 3]); 4] = [
        ([0.55, 0.33, 0.16], [0.36, 0.19, 0.08]), // oak
        ([0.28, 0.15, 0.08], [0.15, 0.07, 0.03]), // walnut
        ([0.75, 0.55, 0.34], [0.58, 0.39, 0.21]), // maple
        ([0.45, 0.20, 0.12], [0.29, 0.11, 0.06]), // cherry
    ];
    /// Paint colours.
    pub const PAINT: [[f32; 3]; 7] = [
        [0.80, 0.80, 0.76], // off-white
        [0.20, 0.32, 0.45], // navy
        [0.42, 0.52, 0.40], // sage
        [0.62, 0.62, 0.62], // grey
        [0.75, 0.68, 0.52], // beige
        [0.12, 0.12, 0.13], // black
        [0.60, 0.30, 0.25], // terracotta
    ];
    /// Metal colours.
    pub const METAL: [[f32; 3]; 4] = [
        [0.62, 0.62, 0.64], // steel
        [0.66, 0.50, 0.22], // brass
        [0.10, 0.10, 0.11], // black iron
        [0.55, 0.38, 0.28], // bronze
    ];
    /// Plastic colours.
    pub const PLASTIC: [[f32; 3]; 6] = [
        [0.88, 0.88, 0.86], // white
        [0.82, 0.78, 0.66], // ivory
        [0.40, 0.40, 0.42], // grey
        [0.08, 0.08, 0.09], // black
        [0.70, 0.15, 0.12], // red
        [0.15, 0.35, 0.65], // blue
    ];
    /// Book-cover colours.
    pub const BOOK: [[f32; 3]; 8] = [
        [0.55, 0.10, 0.10],
        [0.10, 0.25, 0.50],
        [0.12, 0.40, 0.20],
        [0.80, 0.70, 0.30],
        [0.30, 0.20, 0.40],
        [0.85, 0.85, 0.80],
        [0.15, 0.15, 0.15],
        [0.85, 0.45, 0.15],
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_lanes_give_the_scalar_albedo() {
        let kinds = [
            MaterialKind::Wood,
            MaterialKind::Paint,
            MaterialKind::Metal,
            MaterialKind::Plastic,
            MaterialKind::Gripper,
        ];
        for (k, kind) in kinds.into_iter().enumerate() {
            let material = Material {
                kind,
                base: [0.55, 0.33, 0.16],
                accent: [0.36, 0.19, 0.08],
                frequency: 37.0,
                seed: 0x1234_5678 + k as u32,
            };
            let mut differing = 0;
            for i in 0..1000 {
                let points: [[f32; 3]; 4] = std::array::from_fn(|lane| {
                    let t = (4 * i + lane) as f32;
                    [t * 0.0037 - 1.3, t * 0.0011 - 0.4, 0.7 - t * 0.0007]
                });
                let p4 = [0, 1, 2].map(|a| f32x4::from(points.map(|p| p[a])));
                let (albedo4, ks4, e4) = material.albedo4(p4);
                for (lane, p) in points.iter().enumerate() {
                    let (albedo, ks, e) = material.albedo(*p);
                    assert_eq!((ks, e), (ks4, e4), "{kind:?}");
                    for c in 0..3 {
                        let got = albedo4[c].to_array()[lane];
                        // A point within rounding of a cell or ring boundary may fall on
                        // the other side of it in one of the two.
                        if (got - albedo[c]).abs() > 1e-5 {
                            differing += 1;
                        }
                    }
                }
            }
            assert!(
                differing <= 12,
                "{kind:?}: {differing} of 12000 channels differ"
            );
        }
    }

    #[test]
    fn noise_is_bounded_and_deterministic() {
        for i in 0..1000 {
            let p = [i as f32 * 0.37, i as f32 * 0.11, -(i as f32) * 0.07];
            let n = value_noise(p, 3);
            assert!((0.0..1.0).contains(&n));
            assert_eq!(n, value_noise(p, 3));
        }
    }
}
