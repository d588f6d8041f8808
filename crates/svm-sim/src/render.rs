//! A software rasterizer for the D405-like wrist camera: z-buffered triangles, deferred
//! shading with procedural materials, then the sensor model (depth range, distance-dependent
//! depth noise, dropout at random and at depth edges, RGB noise).
//!
//! Rasterizing beats ray casting here: a frame has some 20 000 triangles (most of them the
//! gripper meshes) and 307 200 pixels, and two cores render it in a few milliseconds.

use bytemuck::cast;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use rayon::prelude::*;
use wide::{f32x4, i32x4, u32x4, CmpEq, CmpGe, CmpGt, CmpLe, CmpLt};

use svm_camera_model::{Pinhole, PinholeF32};

use crate::geometry::TriangleSoup;
use crate::material::{hash32, hash32x4, Material, MaterialKind};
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

/// The nearest surface at a pixel. The depth test runs on inverse depth, which is affine
/// in screen space, so the rasterizer never divides: shading recovers `z = 1 / inv_z` and
/// the perspective-correct barycentrics `b_i = w_i · z` once per pixel.
#[derive(Clone, Copy)]
struct Fragment {
    /// `1 / z`; 0 where nothing was hit.
    inv_z: f32,
    tri: u32,
    /// Screen-space barycentrics over their vertex's depth: `l_i / z_i`.
    w1: f32,
    w2: f32,
}

const EMPTY: Fragment = Fragment {
    inv_z: 0.0,
    tri: u32::MAX,
    w1: 0.0,
    w2: 0.0,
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
    ray_x: Vec<f32>,
    vignette_x: Vec<f32>,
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
        // Each band clears its own rows: a serial clear of the 5 MB buffer would be a
        // frame-sized memset on one core.
        self.fragments.resize(w * h, EMPTY);
        let triangles = &self.triangles;
        let k32 = k.to_f32();
        self.fragments
            .par_chunks_mut(w * BAND_ROWS)
            .enumerate()
            .for_each(|(band, frags)| {
                let y_start = (band * BAND_ROWS) as i32;
                let y_end = y_start + (frags.len() / w) as i32 - 1;
                frags.fill(EMPTY);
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
        // Pixel rays and vignetting are separable into a column and a row term; the column
        // tables are padded to whole SIMD chunks.
        let padded = w.div_ceil(LANES) * LANES;
        self.ray_x.clear();
        self.ray_x
            .extend((0..padded).map(|x| (x as f32 - k32.cx) / k32.fx));
        self.vignette_x.clear();
        self.vignette_x.extend((0..padded).map(|x| {
            let du = (x as f32 - k32.cx) / k32.cx;
            1.0 - 0.18 * du * du
        }));
        let pass = ShadePass {
            fragments: &self.fragments,
            triangles: &self.triangles,
            surfaces: &self.surfaces,
            robot_surfaces,
            shading,
            ray_x: &self.ray_x,
            vignette_x: &self.vignette_x,
            k: k32,
            width: w,
            height: h,
            seed,
            gamma: gamma_table(),
            normal: normal_table(),
            dark_dropout: depth_model.dark_dropout as f32,
            edge_dropout: cam.edge_dropout as f32,
            rgb_sigma: cam.rgb_noise as f32,
            units_per_m: (1.0 / cam.depth_scale_m) as f32,
            depth_range: (cam.depth_min_m as f32, cam.depth_max_m as f32),
            noise_base_m: depth_model.noise_base_m as f32,
            noise_quadratic: depth_model.noise_quadratic as f32,
            depth_scale: depth_model.scale as f32,
        };
        out.rgb
            .par_chunks_mut(3 * w)
            .zip(out.depth.par_chunks_mut(w))
            .zip(out.gripper_mask.par_chunks_mut(w))
            .zip(out.owner.par_chunks_mut(w))
            .zip(out.true_depth.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, ((((rgb, depth), mask), owner), true_depth))| {
                pass.row(
                    y,
                    RowOut {
                        rgb,
                        depth,
                        mask,
                        owner,
                        true_depth,
                    },
                );
            });
    }
}

/// Pixels shaded together: one SSE register of `f32`.
const LANES: usize = 4;

/// One row's outputs.
struct RowOut<'a> {
    rgb: &'a mut [u8],
    depth: &'a mut [u16],
    mask: &'a mut [u8],
    owner: &'a mut [u32],
    true_depth: &'a mut [f32],
}

/// Everything the shading pass of one frame reads: the rasterized fragments, the per-owner
/// surfaces, the light and the sensor model.
struct ShadePass<'a> {
    fragments: &'a [Fragment],
    triangles: &'a [CamTriangle],
    surfaces: &'a [Surface],
    /// Index in `surfaces` of the first robot part.
    robot_surfaces: usize,
    shading: Shading,
    /// `(x - cx) / fx` per column: the ray through a pixel at unit depth.
    ray_x: &'a [f32],
    vignette_x: &'a [f32],
    k: PinholeF32,
    width: usize,
    height: usize,
    seed: u32,
    gamma: &'static [f32; 4096],
    normal: &'static [f32; 4096],
    dark_dropout: f32,
    edge_dropout: f32,
    rgb_sigma: f32,
    units_per_m: f32,
    depth_range: (f32, f32),
    noise_base_m: f32,
    noise_quadratic: f32,
    depth_scale: f32,
}

impl ShadePass<'_> {
    fn surface_of(&self, owner: u32) -> Option<&Surface> {
        if owner >= ROBOT_OWNER_BASE {
            self.surfaces
                .get(self.robot_surfaces + (owner - ROBOT_OWNER_BASE) as usize)
        } else {
            self.surfaces.get(owner as usize)
        }
    }

    /// Shades row `y` and applies the sensor model, [`LANES`] pixels at a time: lighting,
    /// sRGB encoding, noise and depth in SIMD across the pixels, and the procedural albedo
    /// too where the four pixels are one surface (per pixel where they are not).
    fn row(&self, y: usize, out: RowOut<'_>) {
        let w = self.width;
        let RowOut {
            rgb,
            depth,
            mask,
            owner,
            true_depth,
        } = out;
        let ray_y = (y as f32 - self.k.cy) / self.k.fy;
        let dv = (y as f32 - self.k.cy) / self.k.cy;
        let vignette_y = f32x4::splat(0.18 * dv * dv);
        let fragments = &self.fragments[y * w..(y + 1) * w];
        let light = self.shading.light;
        let (light_x, light_y, light_z) = (
            f32x4::splat(light.x),
            f32x4::splat(light.y),
            f32x4::splat(light.z),
        );
        let lane_index = u32x4::from([0, 1, 2, 3]);
        for x0 in (0..w).step_by(LANES) {
            let lanes = LANES.min(w - x0);
            // Depth from inverse depth, 0 where nothing was hit.
            let mut inv_z = [0.0f32; LANES];
            for i in 0..lanes {
                inv_z[i] = fragments[x0 + i].inv_z;
            }
            let inv_zv = f32x4::from(inv_z);
            let hit = inv_zv.cmp_gt(f32x4::ZERO);
            let zv = hit.blend(f32x4::ONE / inv_zv, f32x4::ZERO);
            let z = zv.to_array();
            // Gather: what each pixel hit and its interpolated normal.
            let mut normal = [[0.0f32; LANES]; 3];
            let mut surfaces: [Option<&Surface>; LANES] = [None; LANES];
            for i in 0..lanes {
                let x = x0 + i;
                let frag = &fragments[x];
                let hit = self
                    .triangles
                    .get(frag.tri as usize)
                    .and_then(|tri| Some((tri, self.surface_of(tri.owner)?)));
                let Some((tri, surface)) = hit else {
                    owner[x] = NO_OWNER;
                    mask[x] = 0;
                    continue;
                };
                owner[x] = tri.owner;
                mask[x] = if tri.owner >= ROBOT_OWNER_BASE {
                    255
                } else {
                    0
                };
                let (b1, b2) = (frag.w1 * z[i], frag.w2 * z[i]);
                let n = tri.n[0] * (1.0 - b1 - b2) + tri.n[1] * b1 + tri.n[2] * b2;
                for axis in 0..3 {
                    normal[axis][i] = n[axis];
                }
                surfaces[i] = Some(surface);
            }
            // The fragment lies on the pixel's ray at depth z.
            let px = lanes_at(self.ray_x, x0) * zv;
            let py = f32x4::splat(ray_y) * zv;

            let SurfaceLanes {
                albedo,
                specular_strength,
                exponent,
                dropout: surface_dropout,
            } = surface_lanes(&surfaces, [px, py, zv]);
            // Stereo loses more on metal (specular) and dark (textureless) surfaces. A pixel
            // that hit nothing has no depth to drop.
            let dark = (albedo[0] + albedo[1] + albedo[2]).cmp_lt(f32x4::splat(3.0 * DARK_ALBEDO));
            let dropout = dark.blend(
                surface_dropout.max(f32x4::splat(self.dark_dropout)),
                surface_dropout,
            );

            // Lighting: Blinn–Phong over the albedo, in the optical frame.
            let inv_p = f32x4::ONE
                / (px * px + py * py + zv * zv)
                    .max(f32x4::splat(1e-18))
                    .sqrt();
            let (vx, vy, vz) = (-px * inv_p, -py * inv_p, -zv * inv_p);
            let (mut nx, mut ny, mut nz) = (
                f32x4::from(normal[0]),
                f32x4::from(normal[1]),
                f32x4::from(normal[2]),
            );
            let len2 = nx * nx + ny * ny + nz * nz;
            let inv_n = len2
                .cmp_gt(f32x4::splat(1e-24))
                .blend(f32x4::ONE / len2.sqrt(), f32x4::ONE);
            // A normal turned away from the camera is the back of a two-sided surface.
            let facing = (nx * vx + ny * vy + nz * vz).cmp_lt(f32x4::ZERO);
            let sign = facing.blend(-inv_n, inv_n);
            nx *= sign;
            ny *= sign;
            nz *= sign;
            let diffuse = (nx * light_x + ny * light_y + nz * light_z).max(f32x4::ZERO);
            let (hx, hy, hz) = (light_x + vx, light_y + vy, light_z + vz);
            let inv_h = f32x4::ONE
                / (hx * hx + hy * hy + hz * hz)
                    .max(f32x4::splat(1e-18))
                    .sqrt();
            let n_dot_h = ((nx * hx + ny * hy + nz * hz) * inv_h).max(f32x4::ZERO);
            let specular = specular_strength * power(n_dot_h, exponent) * self.shading.intensity;
            let shade = f32x4::splat(self.shading.intensity) * diffuse + self.shading.ambient;

            // Vignetting, sRGB encoding, then sensor noise. Three hashes per pixel feed all
            // of it: 12-bit indices into a Gaussian table for RGB and depth, 16-bit uniforms
            // for dropout.
            let vignette = lanes_at(self.vignette_x, x0) - vignette_y;
            let pixel = u32x4::splat((y * w + x0) as u32) + lane_index;
            let ha = hash32x4(pixel ^ u32x4::splat(self.seed));
            let hb = hash32x4(ha ^ u32x4::splat(0x68e3_1da4));
            let hc = hash32x4(hb ^ u32x4::splat(0x1b56_c4e9));
            let twelve = u32x4::splat(0xfff);
            let noise_index = [ha & twelve, (ha >> 12u32) & twelve, hb & twelve];
            for c in 0..3 {
                let color = hit.blend(albedo[c] * shade + specular, f32x4::splat(0.02));
                let linear = (color * vignette).max(f32x4::ZERO).min(f32x4::ONE);
                let index = (linear * 4095.0).trunc_int().to_array();
                let noise_at = noise_index[c].to_array();
                let mut encoded = [0.0f32; LANES];
                let mut noise = [0.0f32; LANES];
                for i in 0..LANES {
                    encoded[i] = self.gamma[index[i] as usize & 0xfff];
                    noise[i] = self.normal[noise_at[i] as usize];
                }
                let value = (f32x4::from(encoded) + f32x4::from(noise) * self.rgb_sigma + 0.5)
                    .max(f32x4::ZERO)
                    .min(f32x4::splat(255.0))
                    .trunc_int()
                    .to_array();
                for i in 0..lanes {
                    rgb[3 * (x0 + i) + c] = value[i] as u8;
                }
            }

            // Depth: valid range, noise growing with distance, dropout at random and at
            // depth edges.
            let (depth_min, depth_max) = self.depth_range;
            let in_range =
                hit & zv.cmp_ge(f32x4::splat(depth_min)) & zv.cmp_le(f32x4::splat(depth_max));
            let to_unit = 1.0 / 65536.0;
            let dropout_draw = f32x4::from_i32x4(cast(hc & u32x4::splat(0xffff))) * to_unit;
            let kept = in_range & dropout_draw.cmp_ge(dropout);
            let edge_draw = f32x4::from_i32x4(cast(hc >> 16u32)) * to_unit;
            let edge_candidate =
                (kept & edge_draw.cmp_lt(f32x4::splat(self.edge_dropout))).to_array();
            let depth_noise_at = ((hb >> 12u32) & twelve).to_array();
            let mut depth_noise = [0.0f32; LANES];
            for i in 0..LANES {
                depth_noise[i] = self.normal[depth_noise_at[i] as usize];
            }
            let sigma = f32x4::splat(self.noise_quadratic) * zv * zv + self.noise_base_m;
            let noisy = zv * self.depth_scale + sigma * f32x4::from(depth_noise);
            let units = (noisy * self.units_per_m + 0.5).floor();
            let valid =
                kept & units.cmp_ge(f32x4::ONE) & units.cmp_le(f32x4::splat(u16::MAX as f32));
            let units = valid.blend(units, f32x4::ZERO).trunc_int().to_array();
            for i in 0..lanes {
                let x = x0 + i;
                true_depth[x] = z[i];
                let edge = edge_candidate[i] != 0.0
                    && is_depth_edge(self.fragments, x, y, w, self.height, inv_z[i]);
                depth[x] = if edge { 0 } else { units[i] as u16 };
            }
        }
    }
}

/// What four pixels' surfaces give them at their points (optical frame): albedo, specular
/// strength and exponent, and the surface's own depth dropout (0 where nothing was hit).
struct SurfaceLanes {
    albedo: [f32x4; 3],
    specular_strength: f32x4,
    exponent: i32x4,
    dropout: f32x4,
}

/// [`SurfaceLanes`] of four pixels: in SIMD where they are one surface (most chunks), one by
/// one where they are not.
#[inline]
fn surface_lanes(surfaces: &[Option<&Surface>; LANES], p: [f32x4; 3]) -> SurfaceLanes {
    if let [Some(a), Some(b), Some(c), Some(d)] = *surfaces {
        if std::ptr::eq(a, b) && std::ptr::eq(a, c) && std::ptr::eq(a, d) {
            let (r, t) = (&a.rotation, &a.translation);
            let texture_point = [0, 1, 2]
                .map(|row| p[0] * r[(row, 0)] + p[1] * r[(row, 1)] + p[2] * r[(row, 2)] + t[row]);
            let (albedo, ks, e) = a.material.albedo4(texture_point);
            return SurfaceLanes {
                albedo,
                specular_strength: f32x4::splat(ks),
                exponent: i32x4::splat(e),
                dropout: f32x4::splat(a.dropout),
            };
        }
    }
    let p = p.map(|axis| axis.to_array());
    let mut albedo = [[0.0f32; LANES]; 3];
    let mut specular_strength = [0.0f32; LANES];
    let mut exponent = [0i32; LANES];
    let mut dropout = [0.0f32; LANES];
    for (i, surface) in surfaces.iter().enumerate() {
        let Some(surface) = surface else { continue };
        let point = Vector3::new(p[0][i], p[1][i], p[2][i]);
        let texture_point = surface.rotation * point + surface.translation;
        let (a, ks, e) =
            surface
                .material
                .albedo([texture_point.x, texture_point.y, texture_point.z]);
        for c in 0..3 {
            albedo[c][i] = a[c];
        }
        specular_strength[i] = ks;
        exponent[i] = e;
        dropout[i] = surface.dropout;
    }
    SurfaceLanes {
        albedo: albedo.map(f32x4::from),
        specular_strength: f32x4::from(specular_strength),
        exponent: i32x4::from(exponent),
        dropout: f32x4::from(dropout),
    }
}

/// `LANES` consecutive values of a padded column table.
#[inline]
fn lanes_at(table: &[f32], x0: usize) -> f32x4 {
    let mut lanes = [0.0f32; LANES];
    lanes.copy_from_slice(&table[x0..x0 + LANES]);
    f32x4::from(lanes)
}

/// `x^exponent` per lane by binary powering (materials' exponents are under 64).
#[inline]
fn power(x: f32x4, exponent: i32x4) -> f32x4 {
    let mut result = f32x4::ONE;
    let mut square = x;
    for bit in 0..6u32 {
        let set: f32x4 = cast(((exponent >> bit) & i32x4::ONE).cmp_eq(i32x4::ONE));
        result = set.blend(result * square, result);
        square *= square;
    }
    result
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

/// A depth edge: a 4-neighbour more than 3 % of the depth away (stereo loses these). With
/// inverse depths `iz` here and `io` there, `|1/io - 1/iz| > 0.03 / iz` is
/// `|iz - io| > 0.03 · io`, and a neighbour that hit nothing has `io = 0`.
fn is_depth_edge(frags: &[Fragment], x: usize, y: usize, w: usize, h: usize, inv_z: f32) -> bool {
    let check = |xx: usize, yy: usize| {
        let o = frags[yy * w + xx].inv_z;
        o > 0.0 && (o - inv_z).abs() > 0.03 * o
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
            let f = &mut frags[row + x as usize];
            if iz > f.inv_z {
                *f = Fragment {
                    inv_z: iz,
                    tri: index,
                    w1: l1 * inv_z[1],
                    w2: l2 * inv_z[2],
                };
            }
        }
    }
}
