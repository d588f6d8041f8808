//! A software rasterizer for the D405-like wrist camera: z-buffered triangles, deferred
//! shading with procedural materials, then the sensor model (depth range, distance-dependent
//! depth noise, dropout at random and at depth edges, RGB noise).
//!
//! Rasterizing beats ray casting here: a frame has some 20 000 triangles (most of them the
//! gripper meshes) and 307 200 pixels, and two cores render it in a few milliseconds.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rayon::prelude::*;

use svm_camera_model::{Pinhole, PinholeF32};

use crate::geometry::TriangleSoup;
use crate::material::{hash32, Material, MaterialKind};
use crate::robot::{DepthModel, DARK_ALBEDO};
use crate::spec::CameraSpec;

/// The simulated camera of a scene spec.
pub fn camera_of(c: &CameraSpec) -> Pinhole {
    Pinhole {
        width: c.width,
        height: c.height,
        fx: c.fx,
        fy: c.fy,
        cx: c.cx,
        cy: c.cy,
    }
}

/// A rendered sensor frame (what the pipeline may see) plus evaluation-only truth.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Interleaved RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Depth in units of `depth_scale_m`, 0 = no depth.
    pub depth: Vec<u16>,
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// Truth: 255 where the gripper is in view.
    pub gripper_mask: Vec<u8>,
    /// Truth: which surface owns each pixel (a solid's index, [`ROBOT_OWNER_BASE`] + a robot
    /// part, or [`NO_OWNER`]).
    pub owner: Vec<u32>,
    /// Truth: noise-free depth along the optical axis (m), 0 where nothing was hit.
    pub true_depth: Vec<f32>,
}

impl Frame {
    /// An empty `width × height` frame.
    pub fn new(width: u32, height: u32, depth_scale_m: f64) -> Self {
        let n = (width * height) as usize;
        Self {
            width,
            height,
            rgb: vec![0; 3 * n],
            depth: vec![0; n],
            depth_scale_m,
            gripper_mask: vec![0; n],
            owner: vec![NO_OWNER; n],
            true_depth: vec![0.0; n],
        }
    }
}

/// `owner` value of pixels that hit nothing.
pub const NO_OWNER: u32 = u32::MAX;
/// Robot parts are encoded as `ROBOT_OWNER_BASE + part index`.
pub const ROBOT_OWNER_BASE: u32 = 1 << 30;

/// A mesh attached to a link, with its material, in the link frame.
#[derive(Clone, Debug)]
pub struct LinkMesh {
    /// The link's name.
    pub name: String,
    /// Its triangles, in the link frame.
    pub soup: TriangleSoup,
    /// Its material.
    pub material: Material,
}

/// Lighting in the optical frame for one render.
#[derive(Clone, Copy, Debug)]
pub struct Lighting {
    /// Unit vector from the surface to the light, in odom.
    pub direction: Vector3<f64>,
    /// Directional intensity.
    pub intensity: f64,
    /// Ambient intensity.
    pub ambient: f64,
}

/// Everything one frame needs.
pub struct RenderRequest<'a> {
    /// The camera's intrinsics.
    pub intrinsics: Pinhole,
    /// The camera's sensor model.
    pub camera: &'a CameraSpec,
    /// This episode's depth noise, scale bias and material dropout.
    pub depth: DepthModel,
    /// The true camera pose.
    pub odom_from_camera: Isometry3<f64>,
    /// Scene triangles in odom; `owner` is the solid index.
    pub scene: &'a TriangleSoup,
    /// `solid_from_odom` for each solid (texture coordinates) and its material.
    pub solid_from_odom: &'a [Isometry3<f64>],
    /// Each solid's material.
    pub solid_material: &'a [Material],
    /// Robot meshes with their current `odom_from_link`.
    pub robot: &'a [(Isometry3<f64>, &'a LinkMesh)],
    /// The light.
    pub lighting: Lighting,
    /// Seeds the sensor noise of this frame.
    pub noise_seed: u64,
}

#[derive(Clone, Copy)]
struct Fragment {
    z: f32,
    tri: u32,
    b1: f32,
    b2: f32,
}

const EMPTY: Fragment = Fragment {
    z: f32::INFINITY,
    tri: u32::MAX,
    b1: 0.0,
    b2: 0.0,
};

/// A triangle in the optical frame, after near-plane clipping.
#[derive(Clone, Copy)]
struct CamTriangle {
    p: [Vector3<f32>; 3],
    n: [Vector3<f32>; 3],
    owner: u32,
    /// Screen-space bounding box, clamped to the image.
    bbox: [i32; 4],
}

/// Reusable buffers; one per camera.
#[derive(Default)]
pub struct Renderer {
    fragments: Vec<Fragment>,
    triangles: Vec<CamTriangle>,
    surfaces: Vec<Surface>,
}

const NEAR: f32 = 0.01;
const BAND_ROWS: usize = 16;

impl Renderer {
    /// A renderer with empty buffers (they grow to the first frame's size).
    pub fn new() -> Self {
        Self::default()
    }

    /// Renders one frame into `out` (resized if needed).
    pub fn render(&mut self, req: &RenderRequest<'_>, out: &mut Frame) {
        let k = req.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        if out.width != k.width || out.height != k.height {
            *out = Frame::new(k.width, k.height, req.camera.depth_scale_m);
        }
        out.depth_scale_m = req.camera.depth_scale_m;
        let camera_from_odom = req.odom_from_camera.inverse();

        // 1. Triangles into the optical frame, near-clipped, with screen bounding boxes.
        self.triangles.clear();
        let scene_tf = camera_from_odom.cast::<f32>();
        for i in 0..req.scene.len() {
            push_clipped(
                &mut self.triangles,
                &scene_tf,
                &req.scene.vertices[i],
                &req.scene.normals[i],
                req.scene.owner[i],
                &k,
                true,
            );
        }
        for (part, (odom_from_link, mesh)) in req.robot.iter().enumerate() {
            let tf = (camera_from_odom * odom_from_link).cast::<f32>();
            for i in 0..mesh.soup.len() {
                push_clipped(
                    &mut self.triangles,
                    &tf,
                    &mesh.soup.vertices[i],
                    &mesh.soup.normals[i],
                    ROBOT_OWNER_BASE + part as u32,
                    &k,
                    false,
                );
            }
        }

        // 2. Rasterize in horizontal bands, one rayon task per band.
        self.fragments.clear();
        self.fragments.resize(w * h, EMPTY);
        let triangles = &self.triangles;
        let k32 = k.to_f32();
        self.fragments
            .par_chunks_mut(w * BAND_ROWS)
            .enumerate()
            .for_each(|(band, frags)| {
                let y_start = (band * BAND_ROWS) as i32;
                let y_end = y_start + (frags.len() / w) as i32 - 1;
                for (index, tri) in triangles.iter().enumerate() {
                    if tri.bbox[3] < y_start || tri.bbox[1] > y_end {
                        continue;
                    }
                    raster_triangle(tri, index as u32, frags, w, y_start, y_end, &k32);
                }
            });

        // 3. Shade and apply the sensor model, row by row.
        let light_cam = (camera_from_odom.rotation * req.lighting.direction).cast::<f32>();
        let shading = Shading {
            light: light_cam,
            intensity: req.lighting.intensity as f32,
            ambient: req.lighting.ambient as f32,
        };
        let fragments = &self.fragments;
        let cam = req.camera;
        let seed = hash32((req.noise_seed as u32) ^ hash32((req.noise_seed >> 32) as u32));
        // What each owner needs per pixel, looked up once per frame rather than per pixel:
        // its material, where its texture lives, and its dropout.
        let depth_model = req.depth;
        let base_dropout = cam.depth_dropout as f32;
        self.surfaces.clear();
        let surface = |material: &Material, texture_from_camera: Option<Isometry3<f64>>| {
            let (rotation, translation) = match texture_from_camera {
                Some(t) => (
                    t.rotation.to_rotation_matrix().matrix().cast::<f32>(),
                    t.translation.vector.cast::<f32>(),
                ),
                None => (Matrix3::identity(), Vector3::zeros()),
            };
            let dropout = if material.kind == MaterialKind::Metal {
                base_dropout.max(depth_model.metal_dropout as f32)
            } else {
                base_dropout
            };
            Surface {
                material: *material,
                rotation,
                translation,
                dropout,
            }
        };
        for (solid_from_odom, material) in req.solid_from_odom.iter().zip(req.solid_material) {
            self.surfaces.push(surface(
                material,
                Some(solid_from_odom * req.odom_from_camera),
            ));
        }
        let robot_surfaces = self.surfaces.len();
        for (_, mesh) in req.robot {
            self.surfaces.push(surface(&mesh.material, None));
        }
        let surfaces = &self.surfaces;
        let surface_of = |owner: u32| -> Option<&Surface> {
            if owner >= ROBOT_OWNER_BASE {
                surfaces.get(robot_surfaces + (owner - ROBOT_OWNER_BASE) as usize)
            } else {
                surfaces.get(owner as usize)
            }
        };
        let gamma = gamma_table();
        let normal = normal_table();
        let dark_dropout = depth_model.dark_dropout as f32;
        let rgb_sigma = cam.rgb_noise as f32;
        let units_per_m = 1.0 / cam.depth_scale_m;
        let edge_dropout = cam.edge_dropout as f32;
        let (depth_min, depth_max) = (cam.depth_min_m as f32, cam.depth_max_m as f32);
        // Vignetting is separable into a column and a row term.
        let vignette_x: Vec<f32> = (0..w)
            .map(|x| {
                let du = (x as f32 - k32.cx) / k32.cx;
                1.0 - 0.18 * du * du
            })
            .collect();
        out.rgb
            .par_chunks_mut(3 * w)
            .zip(out.depth.par_chunks_mut(w))
            .zip(out.gripper_mask.par_chunks_mut(w))
            .zip(out.owner.par_chunks_mut(w))
            .zip(out.true_depth.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, ((((rgb, depth), mask), owner), true_depth))| {
                let dv = (y as f32 - k32.cy) / k32.cy;
                let vignette_y = 0.18 * dv * dv;
                let row = &fragments[y * w..(y + 1) * w];
                for (x, frag) in row.iter().enumerate() {
                    let pixel = (y * w + x) as u32;
                    let hit = triangles
                        .get(frag.tri as usize)
                        .and_then(|tri| Some((tri, surface_of(tri.owner)?)));
                    let (color, z, dropout_p) = match hit {
                        None => {
                            owner[x] = NO_OWNER;
                            mask[x] = 0;
                            ([0.02f32, 0.02, 0.02], 0.0f32, base_dropout)
                        }
                        Some((tri, surface)) => {
                            owner[x] = tri.owner;
                            mask[x] = if tri.owner >= ROBOT_OWNER_BASE {
                                255
                            } else {
                                0
                            };
                            let (color, dark) = shading.shade(tri, frag, surface);
                            // Stereo loses more on metal (specular) and dark (textureless)
                            // surfaces.
                            let dropout = if dark {
                                surface.dropout.max(dark_dropout)
                            } else {
                                surface.dropout
                            };
                            (color, frag.z, dropout)
                        }
                    };
                    true_depth[x] = z;

                    // Vignetting, then sRGB encoding, then sensor noise.
                    let vignette = vignette_x[x] - vignette_y;
                    // Three hashes per pixel feed all sensor noise: 12-bit indices into a
                    // Gaussian table for RGB and depth, 16-bit uniforms for dropout.
                    let ha = hash32(pixel ^ seed);
                    let hb = hash32(ha ^ 0x68e3_1da4);
                    let hc = hash32(hb ^ 0x1b56_c4e9);
                    let noise = [
                        normal[(ha & 0xfff) as usize],
                        normal[((ha >> 12) & 0xfff) as usize],
                        normal[(hb & 0xfff) as usize],
                    ];
                    let out_rgb = &mut rgb[3 * x..3 * x + 3];
                    for c in 0..3 {
                        let linear = (color[c] * vignette).clamp(0.0, 1.0);
                        let encoded = gamma[(linear * 4095.0) as usize & 0xfff];
                        // `as u8` saturates: no clamp needed.
                        out_rgb[c] = (encoded + noise[c] * rgb_sigma + 0.5) as u8;
                    }

                    // Depth: valid range, noise growing with distance, dropout.
                    depth[x] = 0;
                    if z >= depth_min && z <= depth_max {
                        let dropout = (hc & 0xffff) as f32 / 65536.0 < dropout_p;
                        let edge = !dropout
                            && ((hc >> 16) as f32 / 65536.0) < edge_dropout
                            && is_depth_edge(fragments, x, y, w, h, z);
                        if !dropout && !edge {
                            let zf = z as f64;
                            let sigma =
                                depth_model.noise_base_m + depth_model.noise_quadratic * zf * zf;
                            let noisy = zf * depth_model.scale
                                + sigma * normal[((hb >> 12) & 0xfff) as usize] as f64;
                            let units = (noisy * units_per_m + 0.5).floor();
                            if units >= 1.0 && units <= u16::MAX as f64 {
                                depth[x] = units as u16;
                            }
                        }
                    }
                }
            });
    }
}

/// An owner's shading inputs, resolved once per frame.
#[derive(Clone, Copy)]
struct Surface {
    material: Material,
    /// `texture_from_camera`: the solid's frame for solids (the texture moves with the
    /// object), the optical frame for robot parts.
    rotation: Matrix3<f32>,
    translation: Vector3<f32>,
    /// Depth dropout probability before the dark-surface term.
    dropout: f32,
}

/// The light of one frame, in the optical frame.
struct Shading {
    light: Vector3<f32>,
    intensity: f32,
    ambient: f32,
}

impl Shading {
    /// Linear colour of a fragment (Blinn–Phong over the procedural albedo), and whether
    /// its albedo is dark.
    #[inline]
    fn shade(&self, tri: &CamTriangle, frag: &Fragment, surface: &Surface) -> ([f32; 3], bool) {
        let b0 = 1.0 - frag.b1 - frag.b2;
        let p = tri.p[0] * b0 + tri.p[1] * frag.b1 + tri.p[2] * frag.b2;
        let mut n = tri.n[0] * b0 + tri.n[1] * frag.b1 + tri.n[2] * frag.b2;
        // Reciprocal square roots and products: divisions are the slow part of this loop.
        let len2 = n.norm_squared();
        if len2 > 1e-24 {
            n *= len2.sqrt().recip();
        }
        let view = p * -p.norm().max(1e-9).recip();
        if n.dot(&view) < 0.0 {
            n = -n;
        }
        let texture_point = surface.rotation * p + surface.translation;
        let (albedo, ks, exponent) =
            surface
                .material
                .albedo([texture_point.x, texture_point.y, texture_point.z]);
        let diffuse = n.dot(&self.light).max(0.0);
        let half = self.light + view;
        let half = half * half.norm().recip();
        let specular = ks * specular_power(n.dot(&half).max(0.0), exponent) * self.intensity;
        let shade = self.ambient + self.intensity * diffuse;
        (
            [
                albedo[0] * shade + specular,
                albedo[1] * shade + specular,
                albedo[2] * shade + specular,
            ],
            (albedo[0] + albedo[1] + albedo[2]) / 3.0 < DARK_ALBEDO,
        )
    }
}

/// `x^exponent` with the exponents materials use unrolled into products (a variable `powi`
/// is a call and a loop per pixel).
#[inline]
fn specular_power(x: f32, exponent: i32) -> f32 {
    let x2 = x * x;
    let x4 = x2 * x2;
    let x8 = x4 * x4;
    match exponent {
        12 => x8 * x4,
        16 => x8 * x8,
        20 => x8 * x8 * x4,
        30 => {
            let x16 = x8 * x8;
            x16 * x8 * x4 * x2
        }
        40 => {
            let x32 = x8 * x8 * x8 * x8;
            x32 * x8
        }
        e => x.powi(e),
    }
}

/// A depth edge: a 4-neighbour more than 3 % of the depth away (stereo loses these).
fn is_depth_edge(frags: &[Fragment], x: usize, y: usize, w: usize, h: usize, z: f32) -> bool {
    let threshold = 0.03 * z;
    let check = |xx: usize, yy: usize| {
        let o = frags[yy * w + xx].z;
        o.is_finite() && (o - z).abs() > threshold
    };
    (x > 0 && check(x - 1, y))
        || (x + 1 < w && check(x + 1, y))
        || (y > 0 && check(x, y - 1))
        || (y + 1 < h && check(x, y + 1))
}

/// 4096 quantiles of the standard normal distribution, for table-driven sensor noise.
fn normal_table() -> &'static [f32; 4096] {
    static TABLE: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0f32; 4096];
        for (i, v) in t.iter_mut().enumerate() {
            *v = inverse_normal_cdf((i as f64 + 0.5) / 4096.0) as f32;
        }
        t
    })
}

/// Acklam's rational approximation of the inverse standard normal CDF (|error| < 1.2e-9).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

fn gamma_table() -> &'static [f32; 4096] {
    static TABLE: std::sync::OnceLock<[f32; 4096]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0f32; 4096];
        for (i, v) in t.iter_mut().enumerate() {
            let x = i as f32 / 4095.0;
            let s = if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            };
            *v = s * 255.0;
        }
        t
    })
}

fn push_clipped(
    out: &mut Vec<CamTriangle>,
    tf: &Isometry3<f32>,
    v: &[Point3<f32>; 3],
    n: &[Vector3<f32>; 3],
    owner: u32,
    k: &Pinhole,
    cull_back_faces: bool,
) {
    let p = [tf * v[0], tf * v[1], tf * v[2]].map(|p| p.coords);
    if cull_back_faces {
        // Scene solids are closed with outward normals: faces turned away are hidden.
        let face = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let outward = tf * (n[0] + n[1] + n[2]);
        let face = if face.dot(&outward) < 0.0 {
            -face
        } else {
            face
        };
        if face.dot(&p[0]) > 0.0 {
            return;
        }
    }
    let nn = [tf * n[0], tf * n[1], tf * n[2]];
    let inside = [p[0].z >= NEAR, p[1].z >= NEAR, p[2].z >= NEAR];
    let count = inside.iter().filter(|&&b| b).count();
    let mut emit = |p: [Vector3<f32>; 3], n: [Vector3<f32>; 3]| {
        if let Some(bbox) = screen_bbox(&p, k) {
            out.push(CamTriangle { p, n, owner, bbox });
        }
    };
    match count {
        0 => {}
        3 => emit(p, nn),
        _ => {
            // Sutherland–Hodgman against z = NEAR.
            let mut poly: Vec<(Vector3<f32>, Vector3<f32>)> = Vec::with_capacity(4);
            for i in 0..3 {
                let j = (i + 1) % 3;
                let (a, b) = (p[i], p[j]);
                if inside[i] {
                    poly.push((a, nn[i]));
                }
                if inside[i] != inside[j] {
                    let t = (NEAR - a.z) / (b.z - a.z);
                    poly.push((a + (b - a) * t, nn[i] + (nn[j] - nn[i]) * t));
                }
            }
            for i in 1..poly.len().saturating_sub(1) {
                emit(
                    [poly[0].0, poly[i].0, poly[i + 1].0],
                    [poly[0].1, poly[i].1, poly[i + 1].1],
                );
            }
        }
    }
}

fn screen_bbox(p: &[Vector3<f32>; 3], k: &Pinhole) -> Option<[i32; 4]> {
    let k32 = k.to_f32();
    let mut min = [f32::INFINITY; 2];
    let mut max = [f32::NEG_INFINITY; 2];
    for v in p {
        let s = k32.project(v);
        for a in 0..2 {
            min[a] = min[a].min(s[a]);
            max[a] = max[a].max(s[a]);
        }
    }
    let x0 = min[0].ceil().max(0.0) as i32;
    let y0 = min[1].ceil().max(0.0) as i32;
    let x1 = (max[0].floor() as i64).min(k.width as i64 - 1) as i32;
    let y1 = (max[1].floor() as i64).min(k.height as i64 - 1) as i32;
    if x0 > x1 || y0 > y1 || !max[0].is_finite() || !max[1].is_finite() {
        return None;
    }
    Some([x0, y0, x1, y1])
}

fn raster_triangle(
    tri: &CamTriangle,
    index: u32,
    frags: &mut [Fragment],
    w: usize,
    y_start: i32,
    y_end: i32,
    k: &PinholeF32,
) {
    let s: [[f32; 2]; 3] = tri.p.map(|v| k.project(&v));
    let inv_z = tri.p.map(|v| 1.0 / v.z);
    let area =
        (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[2][0] - s[0][0]) * (s[1][1] - s[0][1]);
    if area.abs() < 1e-9 {
        return;
    }
    let inv_area = 1.0 / area;
    // Barycentrics are affine in (x, y): l_i = ax_i * x + ay_i * y + k_i.
    let ax0 = -(s[2][1] - s[1][1]) * inv_area;
    let ay0 = (s[2][0] - s[1][0]) * inv_area;
    let k0 = (-(s[2][0] - s[1][0]) * s[1][1] + (s[2][1] - s[1][1]) * s[1][0]) * inv_area;
    let ax1 = -(s[0][1] - s[2][1]) * inv_area;
    let ay1 = (s[0][0] - s[2][0]) * inv_area;
    let k1 = (-(s[0][0] - s[2][0]) * s[2][1] + (s[0][1] - s[2][1]) * s[2][0]) * inv_area;
    let y0 = tri.bbox[1].max(y_start);
    let y1 = tri.bbox[3].min(y_end);
    for y in y0..=y1 {
        let py = y as f32;
        // Each barycentric is linear in x along the row: solve for the covered span instead
        // of testing every pixel of the bounding box (big wall triangles cover the image).
        let c0 = ay0 * py + k0;
        let c1 = ay1 * py + k1;
        let constraints = [(ax0, c0), (ax1, c1), (-ax0 - ax1, 1.0 - c0 - c1)];
        let mut lo = tri.bbox[0] as f32;
        let mut hi = tri.bbox[2] as f32;
        let mut empty = false;
        for (a, c) in constraints {
            if a > 1e-12 {
                lo = lo.max(-c / a);
            } else if a < -1e-12 {
                hi = hi.min(-c / a);
            } else if c < 0.0 {
                empty = true;
            }
        }
        if empty || lo > hi {
            continue;
        }
        let x_lo = (lo.ceil() as i32).max(tri.bbox[0]);
        let x_hi = (hi.floor() as i32).min(tri.bbox[2]);
        let row = ((y - y_start) as usize) * w;
        for x in x_lo..=x_hi {
            let px = x as f32;
            let l0 = (ax0 * px + c0).max(0.0);
            let l1 = (ax1 * px + c1).max(0.0);
            let l2 = (1.0 - l0 - l1).max(0.0);
            let iz = l0 * inv_z[0] + l1 * inv_z[1] + l2 * inv_z[2];
            let z = 1.0 / iz;
            let f = &mut frags[row + x as usize];
            if z < f.z {
                *f = Fragment {
                    z,
                    tri: index,
                    b1: l1 * inv_z[1] * z,
                    b2: l2 * inv_z[2] * z,
                };
            }
        }
    }
}
