//! The scene-distribution spec (`config/scenes/default.toml`): camera, imperfections, start
//! pose and per-family geometry, all as data so other distributions need no code change.
//!
//! The types here mirror the scene file key by key (`deny_unknown_fields`); what each key
//! means, its unit and its default are documented once, next to it in
//! `config/scenes/default.toml`, and checked by [`SceneSpec::load`], whose errors name the
//! key. Restating every key here would be a second source that drifts.
#![allow(missing_docs)]

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::material::MaterialKind;

/// The spec the project ships; `--scenes FILE` replaces it.
pub const DEFAULT_SPEC_TOML: &str = include_str!("../../../config/scenes/default.toml");

/// A uniform range `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Span(pub f64, pub f64);

/// An integer range `[min, max]`, both included.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Count(pub u32, pub u32);

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub depth_scale_m: f64,
    pub depth_min_m: f64,
    pub depth_max_m: f64,
    pub depth_dropout: f64,
    pub edge_dropout: f64,
    pub rgb_noise: f64,
    pub fps: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImperfectionSpec {
    pub camera_rotation_deg: f64,
    pub camera_translation_m: f64,
    pub grasp_center_offset_m: f64,
    pub push_tool_offset_m: f64,
    pub push_tool_tilt_deg: f64,
    pub depth_noise_base_m: f64,
    pub depth_noise_quadratic: f64,
    pub depth_scale_bias: f64,
    pub metal_depth_dropout: f64,
    pub dark_depth_dropout: f64,
    pub base_translation_scale: f64,
    pub base_translation_dead_band_m: f64,
    pub base_rotation_scale: f64,
    pub base_rotation_dead_band_deg: f64,
    pub base_turn_slip_m_per_10deg: f64,
    pub heading_drift_deg_per_10cm: f64,
    pub lift_backlash_m: f64,
    pub lift_scale: f64,
    pub arm_backlash_m: f64,
    pub arm_scale: f64,
    pub arm_sag_per_m: f64,
    pub wrist_encoder_offset_deg: f64,
    pub wrist_backlash_deg: f64,
    pub click_noise_px: f64,
}

impl ImperfectionSpec {
    /// Every key with its value, in file order (`--imperfection KEY=VALUE` names these).
    pub fn entries(&self) -> [(&'static str, f64); 24] {
        [
            ("camera_rotation_deg", self.camera_rotation_deg),
            ("camera_translation_m", self.camera_translation_m),
            ("grasp_center_offset_m", self.grasp_center_offset_m),
            ("push_tool_offset_m", self.push_tool_offset_m),
            ("push_tool_tilt_deg", self.push_tool_tilt_deg),
            ("depth_noise_base_m", self.depth_noise_base_m),
            ("depth_noise_quadratic", self.depth_noise_quadratic),
            ("depth_scale_bias", self.depth_scale_bias),
            ("metal_depth_dropout", self.metal_depth_dropout),
            ("dark_depth_dropout", self.dark_depth_dropout),
            ("base_translation_scale", self.base_translation_scale),
            (
                "base_translation_dead_band_m",
                self.base_translation_dead_band_m,
            ),
            ("base_rotation_scale", self.base_rotation_scale),
            (
                "base_rotation_dead_band_deg",
                self.base_rotation_dead_band_deg,
            ),
            (
                "base_turn_slip_m_per_10deg",
                self.base_turn_slip_m_per_10deg,
            ),
            (
                "heading_drift_deg_per_10cm",
                self.heading_drift_deg_per_10cm,
            ),
            ("lift_backlash_m", self.lift_backlash_m),
            ("lift_scale", self.lift_scale),
            ("arm_backlash_m", self.arm_backlash_m),
            ("arm_scale", self.arm_scale),
            ("arm_sag_per_m", self.arm_sag_per_m),
            ("wrist_encoder_offset_deg", self.wrist_encoder_offset_deg),
            ("wrist_backlash_deg", self.wrist_backlash_deg),
            ("click_noise_px", self.click_noise_px),
        ]
    }

    fn slot(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "camera_rotation_deg" => &mut self.camera_rotation_deg,
            "camera_translation_m" => &mut self.camera_translation_m,
            "grasp_center_offset_m" => &mut self.grasp_center_offset_m,
            "push_tool_offset_m" => &mut self.push_tool_offset_m,
            "push_tool_tilt_deg" => &mut self.push_tool_tilt_deg,
            "depth_noise_base_m" => &mut self.depth_noise_base_m,
            "depth_noise_quadratic" => &mut self.depth_noise_quadratic,
            "depth_scale_bias" => &mut self.depth_scale_bias,
            "metal_depth_dropout" => &mut self.metal_depth_dropout,
            "dark_depth_dropout" => &mut self.dark_depth_dropout,
            "base_translation_scale" => &mut self.base_translation_scale,
            "base_translation_dead_band_m" => &mut self.base_translation_dead_band_m,
            "base_rotation_scale" => &mut self.base_rotation_scale,
            "base_rotation_dead_band_deg" => &mut self.base_rotation_dead_band_deg,
            "base_turn_slip_m_per_10deg" => &mut self.base_turn_slip_m_per_10deg,
            "heading_drift_deg_per_10cm" => &mut self.heading_drift_deg_per_10cm,
            "lift_backlash_m" => &mut self.lift_backlash_m,
            "lift_scale" => &mut self.lift_scale,
            "arm_backlash_m" => &mut self.arm_backlash_m,
            "arm_scale" => &mut self.arm_scale,
            "arm_sag_per_m" => &mut self.arm_sag_per_m,
            "wrist_encoder_offset_deg" => &mut self.wrist_encoder_offset_deg,
            "wrist_backlash_deg" => &mut self.wrist_backlash_deg,
            "click_noise_px" => &mut self.click_noise_px,
            _ => return None,
        })
    }

    /// Sets one key (`--imperfection KEY=VALUE`); the error names the key or the value.
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), ImperfectionOverrideError> {
        if !(value.is_finite() && value >= 0.0) {
            return Err(ImperfectionOverrideError::BadValue {
                key: key.to_string(),
                value,
            });
        }
        let slot = self
            .slot(key)
            .ok_or_else(|| ImperfectionOverrideError::UnknownKey(key.to_string()))?;
        *slot = value;
        Ok(())
    }

    /// Every imperfection off: a perfectly calibrated robot and an ideal depth sensor (the
    /// camera's own random and edge dropout stay, as they are part of what a frame is).
    pub fn none() -> Self {
        Self {
            camera_rotation_deg: 0.0,
            camera_translation_m: 0.0,
            grasp_center_offset_m: 0.0,
            push_tool_offset_m: 0.0,
            push_tool_tilt_deg: 0.0,
            depth_noise_base_m: 0.0,
            depth_noise_quadratic: 0.0,
            depth_scale_bias: 0.0,
            metal_depth_dropout: 0.0,
            dark_depth_dropout: 0.0,
            base_translation_scale: 0.0,
            base_translation_dead_band_m: 0.0,
            base_rotation_scale: 0.0,
            base_rotation_dead_band_deg: 0.0,
            base_turn_slip_m_per_10deg: 0.0,
            heading_drift_deg_per_10cm: 0.0,
            lift_backlash_m: 0.0,
            lift_scale: 0.0,
            arm_backlash_m: 0.0,
            arm_scale: 0.0,
            arm_sag_per_m: 0.0,
            wrist_encoder_offset_deg: 0.0,
            wrist_backlash_deg: 0.0,
            click_noise_px: 0.0,
        }
    }

    /// Only `key` as this spec has it, every other imperfection off (`svm eval budget`).
    pub fn only(&self, key: &str) -> Result<Self, ImperfectionOverrideError> {
        let value = self
            .entries()
            .into_iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v)
            .ok_or_else(|| ImperfectionOverrideError::UnknownKey(key.to_string()))?;
        let mut only = Self::none();
        only.set(key, value)?;
        Ok(only)
    }
}

/// Imperfection overrides for diagnosis: all off, then single keys set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImperfectionOverrides {
    /// `--imperfections none`: every imperfection off first.
    pub none: bool,
    /// `--imperfection KEY=VALUE`, in order.
    pub set: Vec<(String, f64)>,
}

impl ImperfectionOverrides {
    /// No override: the scene file as it is.
    pub fn is_empty(&self) -> bool {
        !self.none && self.set.is_empty()
    }

    /// Parses `all`/`none` and the `KEY=VALUE` list of the command line.
    pub fn parse(base: &str, set: &[String]) -> Result<Self, ImperfectionOverrideError> {
        let none = match base {
            "all" => false,
            "none" => true,
            other => {
                return Err(ImperfectionOverrideError::Syntax(format!(
                    "--imperfections {other} (all or none)"
                )))
            }
        };
        let mut pairs = Vec::new();
        for item in set {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| ImperfectionOverrideError::Syntax(item.clone()))?;
            let value: f64 = value
                .trim()
                .parse()
                .map_err(|_| ImperfectionOverrideError::Syntax(item.clone()))?;
            let key = key.trim();
            // Checked here (key and value), so that a typo fails before any process starts.
            ImperfectionSpec::none().set(key, value)?;
            pairs.push((key.to_string(), value));
        }
        Ok(Self { none, set: pairs })
    }
}

/// Why an `--imperfection KEY=VALUE` was refused.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum ImperfectionOverrideError {
    #[error("unknown imperfection `{0}`; the keys are those of [imperfections] in config/scenes/default.toml")]
    UnknownKey(String),
    #[error("imperfection `{key}`: {value} must be zero or positive")]
    BadValue { key: String, value: f64 },
    #[error("`{0}` is not KEY=VALUE")]
    Syntax(String),
}

/// A per-episode random draw: `[a, b]` is uniform; a table is a Gaussian (`sigma`, about
/// `mean` or 0), clipped to `mean ± clip` or redrawn until its magnitude lies in
/// `[abs_min, abs_max]`; a table with only `abs_min`/`abs_max` is a uniform magnitude with a
/// random sign.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Draw {
    Uniform(Span),
    Shaped(ShapedDraw),
}

/// The table form of [`Draw`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapedDraw {
    /// The Gaussian's centre (0 when absent); only with `sigma`, never with
    /// `abs_min`/`abs_max`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub abs_min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub abs_max: Option<f64>,
}

impl Draw {
    /// The largest magnitude this draw can give.
    pub fn max_abs(&self) -> f64 {
        match self {
            Draw::Uniform(s) => s.0.abs().max(s.1.abs()),
            Draw::Shaped(d) => {
                let spread = match (d.clip, d.abs_max, d.sigma) {
                    (Some(c), _, _) => c,
                    (None, Some(m), _) => m,
                    (None, None, Some(s)) => 4.0 * s,
                    _ => 0.0,
                };
                d.mean.map_or(0.0, f64::abs) + spread
            }
        }
    }

    fn check(&self) -> Result<(), String> {
        let finite = |v: Option<f64>| v.is_none_or(|v| v.is_finite() && v >= 0.0);
        match self {
            Draw::Uniform(s) => {
                if !(s.0.is_finite() && s.1.is_finite()) || s.0 > s.1 {
                    return Err(format!("[{}, {}] is not an ordered range", s.0, s.1));
                }
            }
            Draw::Shaped(d) => {
                if !(finite(d.sigma) && finite(d.clip) && finite(d.abs_min) && finite(d.abs_max)) {
                    return Err("sigma, clip, abs_min and abs_max must be zero or positive".into());
                }
                let range = match (d.abs_min, d.abs_max) {
                    (Some(a), Some(b)) if a <= b => true,
                    (None, None) => false,
                    _ => return Err("abs_min and abs_max come together, abs_min <= abs_max".into()),
                };
                if d.sigma.is_none() && !range {
                    return Err("a table needs `sigma` or `abs_min`/`abs_max`".into());
                }
                if let Some(mean) = d.mean {
                    if !mean.is_finite() || d.sigma.is_none() || range {
                        return Err(
                            "`mean` goes with `sigma` (and `clip`), not with `abs_min`/`abs_max`"
                                .into(),
                        );
                    }
                }
                if range && d.clip.is_some() {
                    return Err("`clip` and `abs_min`/`abs_max` exclude each other".into());
                }
                if let (Some(s), Some(a), Some(b)) = (d.sigma, d.abs_min, d.abs_max) {
                    if s <= 0.0 || a > 3.0 * s || b <= a {
                        return Err(format!(
                            "a Gaussian of sigma {s} redrawn into [{a}, {b}] would rarely land"
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    pub arm_m: Span,
}

/// The Stretch arm's travel (m): a start extension must lie within it.
const ARM_TRAVEL_M: f64 = 0.52;

/// Where a family's target starts in the wrist camera's view (`[<family>.start]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyStart {
    pub lateral_m: Draw,
    pub vertical_m: Draw,
    pub surface_yaw_deg: Draw,
    /// Doors only (knob-cabinet, handle-cabinet): where the navigation leaves the camera
    /// depends on which side the door is hinged, as MOSART's goals do. When present, each
    /// door's side is drawn first and its stance replaces the family's `distance_m` and this
    /// table's `surface_yaw_deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hinged: Option<HingedStarts>,
    /// The arm's extension at the start (m), replacing `[start] arm_m` for this family: a
    /// start derived from a navigation leg that hands over with the arm retracted (MOSART's
    /// does) is `[0.0, 0.0]`, since the leg's camera distances are the retracted camera's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_m: Option<Span>,
}

/// The two stances of [`FamilyStart::hinged`] (`[<family>.start.hinged.left]` and `.right]`:
/// the hinge on the left or the right of the door, as seen from the room).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HingedStarts {
    pub left: HingedStance,
    pub right: HingedStance,
}

/// One stance of [`HingedStarts`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HingedStance {
    /// Camera to target at the start (m).
    pub distance_m: Span,
    /// The surface normal's yaw against the camera's heading (deg), positive with the camera
    /// standing toward the hinge.
    pub surface_yaw_deg: Draw,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightingSpec {
    pub intensity: Span,
    pub ambient: Span,
    pub elevation_deg: Span,
    pub azimuth_deg: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KnobShape {
    Cylinder,
    Mushroom,
    Square,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HandleStyle {
    Bar,
    Loop,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Orientation {
    Vertical,
    Horizontal,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ButtonShape {
    Round,
    Square,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnobCabinetSpec {
    pub distance_m: Span,
    pub target_height_m: Span,
    pub wrist_pitch_rad: Span,
    pub start: FamilyStart,
    pub knob_diameter_m: Span,
    pub knob_protrusion_m: Span,
    pub knob_shapes: Vec<KnobShape>,
    pub knob_materials: Vec<MaterialKind>,
    pub door_width_m: Span,
    pub door_height_m: Span,
    pub edge_offset_m: Span,
    pub front_materials: Vec<MaterialKind>,
    pub distractors: Count,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnobDrawerSpec {
    pub distance_m: Span,
    pub target_height_m: Span,
    pub wrist_pitch_rad: Span,
    pub start: FamilyStart,
    pub knob_diameter_m: Span,
    pub knob_protrusion_m: Span,
    pub knob_shapes: Vec<KnobShape>,
    pub knob_materials: Vec<MaterialKind>,
    pub drawer_width_m: Span,
    pub drawer_height_m: Span,
    pub front_materials: Vec<MaterialKind>,
    pub distractors: Count,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandleCabinetSpec {
    pub distance_m: Span,
    pub target_height_m: Span,
    pub wrist_pitch_rad: Span,
    pub start: FamilyStart,
    pub handle_length_m: Span,
    pub bar_radius_m: Span,
    pub standoff_m: Span,
    pub handle_styles: Vec<HandleStyle>,
    pub orientations: Vec<Orientation>,
    pub handle_materials: Vec<MaterialKind>,
    pub door_width_m: Span,
    pub door_height_m: Span,
    pub edge_offset_m: Span,
    pub front_materials: Vec<MaterialKind>,
    pub distractors: Count,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightButtonSpec {
    pub distance_m: Span,
    pub target_height_m: Span,
    pub wrist_pitch_rad: Span,
    pub start: FamilyStart,
    pub plate_size_m: Span,
    pub button_diameter_m: Span,
    pub button_protrusion_m: Span,
    pub button_shapes: Vec<ButtonShape>,
    pub buttons: Count,
    pub plate_materials: Vec<MaterialKind>,
    pub wall_materials: Vec<MaterialKind>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BookPushSpec {
    pub distance_m: Span,
    pub target_height_m: Span,
    pub wrist_pitch_rad: Span,
    pub start: FamilyStart,
    pub book_width_m: Span,
    pub book_height_m: Span,
    pub book_depth_m: Span,
    pub protrusion_m: Span,
    pub books_each_side: Count,
    pub shelf_materials: Vec<MaterialKind>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToggleSwitchSpec {
    pub distance_m: Span,
    pub target_height_m: Span,
    pub wrist_pitch_rad: Span,
    pub start: FamilyStart,
    pub plate_width_m: Span,
    pub plate_height_m: Span,
    pub paddle_width_m: Span,
    pub paddle_height_m: Span,
    pub paddle_tilt_deg: Span,
    /// The half to push stands out of the plate, as on a rocker switch; `false` mirrors the
    /// target's paddle (and draws the others' tilts mirrored), as every scene file did before
    /// the MuJoCo world: there the half to push lay flat against the plate, which MuJoCo's
    /// rocker cannot flip. Kept so the earlier tables reproduce.
    pub pushed_half_out: bool,
    pub gangs: Count,
    pub plate_materials: Vec<MaterialKind>,
    pub wall_materials: Vec<MaterialKind>,
}

/// The physical parameters of the MuJoCo world (`[mujoco]`): what the Rust world has no
/// physics for. Each is drawn per episode from its range; docs/mujoco.md gives each one's
/// source. The Rust world reads none of them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MujocoSpec {
    pub finger_friction: Span,
    pub grip_force_n: Span,
    pub contact_force_n: f64,
    pub door_areal_mass_kg_m2: Span,
    pub hinge_friction_nm: Span,
    pub door_open_limit_deg: f64,
    pub drawer_mass_kg: Span,
    pub slide_friction: Span,
    pub button_travel_m: Span,
    pub button_force_n: Span,
    pub button_switch_fraction: f64,
    pub rocker_force_n: Span,
    pub book_density_kg_m3: Span,
    pub book_friction: Span,
    pub book_push_in_m: f64,
    pub door_open_deg: f64,
    pub drawer_open_m: f64,
    pub opening_axis_error_deg: f64,
    pub opening_hinge_error_m: f64,
}

/// The whole spec file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    pub camera: CameraSpec,
    pub imperfections: ImperfectionSpec,
    pub start: StartSpec,
    pub lighting: LightingSpec,
    #[serde(rename = "knob-cabinet")]
    pub knob_cabinet: KnobCabinetSpec,
    #[serde(rename = "knob-drawer")]
    pub knob_drawer: KnobDrawerSpec,
    #[serde(rename = "handle-cabinet")]
    pub handle_cabinet: HandleCabinetSpec,
    #[serde(rename = "light-button")]
    pub light_button: LightButtonSpec,
    #[serde(rename = "book-push")]
    pub book_push: BookPushSpec,
    #[serde(rename = "toggle-switch")]
    pub toggle_switch: ToggleSwitchSpec,
    pub mujoco: MujocoSpec,
}

/// Why a scene spec was refused.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum LoadSpecError {
    #[error("cannot read scene spec {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("scene spec {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("scene spec {path}: key `{key}`: {problem}")]
    Invalid {
        path: PathBuf,
        key: String,
        problem: String,
    },
}

impl SceneSpec {
    /// The shipped default spec (`config/scenes/default.toml`, compiled in).
    pub fn default_spec() -> Result<Self, LoadSpecError> {
        Self::from_toml_str(DEFAULT_SPEC_TOML, Path::new("config/scenes/default.toml"))
    }

    /// The spec at `path` (`--scenes FILE`), or the shipped default.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, LoadSpecError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::default_spec(),
        }
    }

    /// The spec as scene-file text (what `--imperfection` overrides are written into, so that
    /// every stage reads the same world).
    pub fn to_toml_string(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Applies `--imperfections none` and `--imperfection KEY=VALUE` overrides, in that order.
    pub fn with_overrides(
        mut self,
        overrides: &ImperfectionOverrides,
    ) -> Result<Self, ImperfectionOverrideError> {
        if overrides.none {
            self.imperfections = ImperfectionSpec::none();
        }
        for (key, value) in &overrides.set {
            self.imperfections.set(key, *value)?;
        }
        Ok(self)
    }

    /// Loads and validates a spec file.
    pub fn load(path: &Path) -> Result<Self, LoadSpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadSpecError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates spec text; `path` only names the file in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, LoadSpecError> {
        let spec: SceneSpec = toml::from_str(text).map_err(|e| LoadSpecError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        spec.validate(path)?;
        Ok(spec)
    }

    fn validate(&self, path: &Path) -> Result<(), LoadSpecError> {
        let invalid = |key: &str, problem: String| LoadSpecError::Invalid {
            path: path.to_path_buf(),
            key: key.to_string(),
            problem,
        };
        let span = |key: &str, s: Span, lo: f64, hi: f64| {
            if !(s.0.is_finite() && s.1.is_finite()) || s.0 > s.1 {
                return Err(invalid(
                    key,
                    format!("[{}, {}] is not an ordered range", s.0, s.1),
                ));
            }
            if s.0 < lo || s.1 > hi {
                return Err(invalid(
                    key,
                    format!("[{}, {}] must lie within [{lo}, {hi}]", s.0, s.1),
                ));
            }
            Ok(())
        };
        let count = |key: &str, c: Count| {
            if c.0 > c.1 {
                return Err(invalid(
                    key,
                    format!("[{}, {}] is not an ordered range", c.0, c.1),
                ));
            }
            Ok(())
        };
        fn nonempty<T>(
            list: &[T],
            key: &str,
            invalid: &dyn Fn(&str, String) -> LoadSpecError,
        ) -> Result<(), LoadSpecError> {
            if list.is_empty() {
                return Err(invalid(key, "must name at least one entry".into()));
            }
            Ok(())
        }

        let c = &self.camera;
        if c.width == 0 || c.height == 0 || c.width > 640 || c.height > 480 {
            return Err(invalid(
                "camera.width/height",
                format!(
                    "{}x{} must be at least 1x1 and at most 640x480",
                    c.width, c.height
                ),
            ));
        }
        for (key, v) in [
            ("camera.fx", c.fx),
            ("camera.fy", c.fy),
            ("camera.depth_scale_m", c.depth_scale_m),
            ("camera.fps", c.fps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(key, format!("{v} must be positive")));
            }
        }
        if !(c.depth_min_m > 0.0 && c.depth_min_m < c.depth_max_m) {
            return Err(invalid(
                "camera.depth_min_m",
                "must be positive and below depth_max_m".into(),
            ));
        }
        if c.depth_max_m / c.depth_scale_m > u16::MAX as f64 {
            return Err(invalid(
                "camera.depth_scale_m",
                "depth_max_m / depth_scale_m must fit in 16 bits".into(),
            ));
        }
        for (key, v) in [
            ("camera.depth_dropout", c.depth_dropout),
            ("camera.edge_dropout", c.edge_dropout),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(invalid(key, format!("{v} must lie in [0, 1]")));
            }
        }
        for (key, v) in self.imperfections.entries() {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(
                    &format!("imperfections.{key}"),
                    format!("{v} must be zero or positive"),
                ));
            }
        }
        for (key, v) in [
            (
                "imperfections.metal_depth_dropout",
                self.imperfections.metal_depth_dropout,
            ),
            (
                "imperfections.dark_depth_dropout",
                self.imperfections.dark_depth_dropout,
            ),
            (
                "imperfections.depth_scale_bias",
                self.imperfections.depth_scale_bias,
            ),
        ] {
            if v > 0.5 {
                return Err(invalid(key, format!("{v} must lie in [0, 0.5]")));
            }
        }
        span("start.arm_m", self.start.arm_m, 0.0, ARM_TRAVEL_M)?;
        let starts = [
            ("knob-cabinet", &self.knob_cabinet.start),
            ("knob-drawer", &self.knob_drawer.start),
            ("handle-cabinet", &self.handle_cabinet.start),
            ("light-button", &self.light_button.start),
            ("book-push", &self.book_push.start),
            ("toggle-switch", &self.toggle_switch.start),
        ];
        for (family, start) in starts {
            if let Some(arm) = start.arm_m {
                span(&format!("{family}.start.arm_m"), arm, 0.0, ARM_TRAVEL_M)?;
            }
            let mut draws = vec![
                ("lateral_m".to_owned(), start.lateral_m, 0.2),
                ("vertical_m".to_owned(), start.vertical_m, 0.2),
                ("surface_yaw_deg".to_owned(), start.surface_yaw_deg, 60.0),
            ];
            if let Some(hinged) = &start.hinged {
                if !matches!(family, "knob-cabinet" | "handle-cabinet") {
                    return Err(invalid(
                        &format!("{family}.start.hinged"),
                        "only a door (knob-cabinet, handle-cabinet) has a hinge".into(),
                    ));
                }
                for (side, stance) in [("left", hinged.left), ("right", hinged.right)] {
                    span(
                        &format!("{family}.start.hinged.{side}.distance_m"),
                        stance.distance_m,
                        0.05,
                        1.0,
                    )?;
                    // MOSART stands the base beside a left-hinged door: the wrist camera sees
                    // it up to 55 degrees off its normal.
                    draws.push((
                        format!("hinged.{side}.surface_yaw_deg"),
                        stance.surface_yaw_deg,
                        75.0,
                    ));
                }
            }
            for (key, draw, limit) in draws {
                let key = format!("{family}.start.{key}");
                draw.check().map_err(|problem| invalid(&key, problem))?;
                if draw.max_abs() > limit {
                    return Err(invalid(
                        &key,
                        format!("can reach {}, beyond ±{limit}", draw.max_abs()),
                    ));
                }
            }
        }
        let m = &self.mujoco;
        for (key, range, lo, hi) in [
            ("mujoco.finger_friction", m.finger_friction, 0.05, 3.0),
            ("mujoco.grip_force_n", m.grip_force_n, 0.1, 200.0),
            (
                "mujoco.door_areal_mass_kg_m2",
                m.door_areal_mass_kg_m2,
                0.5,
                100.0,
            ),
            ("mujoco.hinge_friction_nm", m.hinge_friction_nm, 0.0, 20.0),
            ("mujoco.drawer_mass_kg", m.drawer_mass_kg, 0.1, 50.0),
            ("mujoco.slide_friction", m.slide_friction, 0.0, 2.0),
            ("mujoco.button_travel_m", m.button_travel_m, 0.0005, 0.02),
            ("mujoco.button_force_n", m.button_force_n, 0.05, 50.0),
            ("mujoco.rocker_force_n", m.rocker_force_n, 0.05, 50.0),
            (
                "mujoco.book_density_kg_m3",
                m.book_density_kg_m3,
                50.0,
                3000.0,
            ),
            ("mujoco.book_friction", m.book_friction, 0.0, 2.0),
        ] {
            span(key, range, lo, hi)?;
        }
        for (key, v, lo, hi) in [
            ("mujoco.contact_force_n", m.contact_force_n, 0.1, 500.0),
            (
                "mujoco.door_open_limit_deg",
                m.door_open_limit_deg,
                10.0,
                180.0,
            ),
            (
                "mujoco.button_switch_fraction",
                m.button_switch_fraction,
                0.0,
                1.0,
            ),
            ("mujoco.book_push_in_m", m.book_push_in_m, 0.0, 0.3),
            ("mujoco.door_open_deg", m.door_open_deg, 1.0, 179.0),
            ("mujoco.drawer_open_m", m.drawer_open_m, 0.01, 1.0),
            (
                "mujoco.opening_axis_error_deg",
                m.opening_axis_error_deg,
                0.0,
                30.0,
            ),
            (
                "mujoco.opening_hinge_error_m",
                m.opening_hinge_error_m,
                0.0,
                0.2,
            ),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(invalid(key, format!("{v} must lie in [{lo}, {hi}]")));
            }
        }
        if m.door_open_deg >= m.door_open_limit_deg {
            return Err(invalid(
                "mujoco.door_open_deg",
                format!(
                    "{} must be below door_open_limit_deg ({})",
                    m.door_open_deg, m.door_open_limit_deg
                ),
            ));
        }
        span("lighting.intensity", self.lighting.intensity, 0.0, 10.0)?;
        span("lighting.ambient", self.lighting.ambient, 0.0, 2.0)?;
        span(
            "lighting.elevation_deg",
            self.lighting.elevation_deg,
            -90.0,
            90.0,
        )?;
        span(
            "lighting.azimuth_deg",
            self.lighting.azimuth_deg,
            -180.0,
            180.0,
        )?;

        let pitch = (-1.57, 0.56);
        let k = &self.knob_cabinet;
        span(
            "knob-cabinet.distance_m",
            self.knob_cabinet.distance_m,
            0.05,
            1.0,
        )?;
        span("knob-cabinet.target_height_m", k.target_height_m, 0.1, 1.6)?;
        span(
            "knob-cabinet.wrist_pitch_rad",
            k.wrist_pitch_rad,
            pitch.0,
            pitch.1,
        )?;
        span(
            "knob-cabinet.knob_diameter_m",
            k.knob_diameter_m,
            0.005,
            0.1,
        )?;
        span(
            "knob-cabinet.knob_protrusion_m",
            k.knob_protrusion_m,
            0.005,
            0.08,
        )?;
        span("knob-cabinet.door_width_m", k.door_width_m, 0.15, 1.2)?;
        span("knob-cabinet.door_height_m", k.door_height_m, 0.15, 1.5)?;
        span("knob-cabinet.edge_offset_m", k.edge_offset_m, 0.02, 0.2)?;
        nonempty(&k.knob_shapes, "knob-cabinet.knob_shapes", &invalid)?;
        nonempty(&k.knob_materials, "knob-cabinet.knob_materials", &invalid)?;
        nonempty(&k.front_materials, "knob-cabinet.front_materials", &invalid)?;
        count("knob-cabinet.distractors", k.distractors)?;

        let k = &self.knob_drawer;
        span(
            "knob-drawer.distance_m",
            self.knob_drawer.distance_m,
            0.05,
            1.0,
        )?;
        span("knob-drawer.target_height_m", k.target_height_m, 0.1, 1.6)?;
        span(
            "knob-drawer.wrist_pitch_rad",
            k.wrist_pitch_rad,
            pitch.0,
            pitch.1,
        )?;
        span("knob-drawer.knob_diameter_m", k.knob_diameter_m, 0.005, 0.1)?;
        span(
            "knob-drawer.knob_protrusion_m",
            k.knob_protrusion_m,
            0.005,
            0.08,
        )?;
        span("knob-drawer.drawer_width_m", k.drawer_width_m, 0.2, 1.5)?;
        span("knob-drawer.drawer_height_m", k.drawer_height_m, 0.08, 0.5)?;
        nonempty(&k.knob_shapes, "knob-drawer.knob_shapes", &invalid)?;
        nonempty(&k.knob_materials, "knob-drawer.knob_materials", &invalid)?;
        nonempty(&k.front_materials, "knob-drawer.front_materials", &invalid)?;
        count("knob-drawer.distractors", k.distractors)?;

        let h = &self.handle_cabinet;
        span(
            "handle-cabinet.target_height_m",
            h.target_height_m,
            0.1,
            1.6,
        )?;
        span(
            "handle-cabinet.wrist_pitch_rad",
            h.wrist_pitch_rad,
            pitch.0,
            pitch.1,
        )?;
        span(
            "handle-cabinet.handle_length_m",
            h.handle_length_m,
            0.03,
            0.5,
        )?;
        span("handle-cabinet.bar_radius_m", h.bar_radius_m, 0.002, 0.03)?;
        span("handle-cabinet.standoff_m", h.standoff_m, 0.01, 0.08)?;
        span("handle-cabinet.door_width_m", h.door_width_m, 0.15, 1.2)?;
        span("handle-cabinet.door_height_m", h.door_height_m, 0.15, 1.5)?;
        span("handle-cabinet.edge_offset_m", h.edge_offset_m, 0.02, 0.2)?;
        nonempty(&h.handle_styles, "handle-cabinet.handle_styles", &invalid)?;
        nonempty(&h.orientations, "handle-cabinet.orientations", &invalid)?;
        nonempty(
            &h.handle_materials,
            "handle-cabinet.handle_materials",
            &invalid,
        )?;
        nonempty(
            &h.front_materials,
            "handle-cabinet.front_materials",
            &invalid,
        )?;
        count("handle-cabinet.distractors", h.distractors)?;

        let b = &self.light_button;
        span(
            "light-button.distance_m",
            self.light_button.distance_m,
            0.05,
            1.0,
        )?;
        span("light-button.target_height_m", b.target_height_m, 0.1, 1.6)?;
        span(
            "light-button.wrist_pitch_rad",
            b.wrist_pitch_rad,
            pitch.0,
            pitch.1,
        )?;
        span("light-button.plate_size_m", b.plate_size_m, 0.03, 0.3)?;
        span(
            "light-button.button_diameter_m",
            b.button_diameter_m,
            0.005,
            0.06,
        )?;
        span(
            "light-button.button_protrusion_m",
            b.button_protrusion_m,
            0.001,
            0.03,
        )?;
        nonempty(&b.button_shapes, "light-button.button_shapes", &invalid)?;
        nonempty(&b.plate_materials, "light-button.plate_materials", &invalid)?;
        nonempty(&b.wall_materials, "light-button.wall_materials", &invalid)?;
        count("light-button.buttons", b.buttons)?;
        if b.buttons.0 == 0 || b.buttons.1 > 3 {
            return Err(invalid(
                "light-button.buttons",
                "must lie within [1, 3]".into(),
            ));
        }
        if b.plate_size_m.0 < 2.0 * b.button_diameter_m.1 {
            return Err(invalid(
                "light-button.plate_size_m",
                "the smallest plate must hold two of the largest buttons side by side".into(),
            ));
        }

        let b = &self.book_push;
        span("book-push.distance_m", self.book_push.distance_m, 0.05, 1.0)?;
        span("book-push.target_height_m", b.target_height_m, 0.1, 1.6)?;
        span(
            "book-push.wrist_pitch_rad",
            b.wrist_pitch_rad,
            pitch.0,
            pitch.1,
        )?;
        span("book-push.book_width_m", b.book_width_m, 0.005, 0.15)?;
        span("book-push.book_height_m", b.book_height_m, 0.05, 0.5)?;
        span("book-push.book_depth_m", b.book_depth_m, 0.05, 0.4)?;
        span("book-push.protrusion_m", b.protrusion_m, 0.005, 0.15)?;
        nonempty(&b.shelf_materials, "book-push.shelf_materials", &invalid)?;
        count("book-push.books_each_side", b.books_each_side)?;

        let t = &self.toggle_switch;
        span(
            "toggle-switch.distance_m",
            self.toggle_switch.distance_m,
            0.05,
            1.0,
        )?;
        span("toggle-switch.target_height_m", t.target_height_m, 0.1, 1.6)?;
        span(
            "toggle-switch.wrist_pitch_rad",
            t.wrist_pitch_rad,
            pitch.0,
            pitch.1,
        )?;
        span("toggle-switch.plate_width_m", t.plate_width_m, 0.03, 0.3)?;
        span("toggle-switch.plate_height_m", t.plate_height_m, 0.03, 0.3)?;
        span("toggle-switch.paddle_width_m", t.paddle_width_m, 0.005, 0.1)?;
        span(
            "toggle-switch.paddle_height_m",
            t.paddle_height_m,
            0.01,
            0.2,
        )?;
        span(
            "toggle-switch.paddle_tilt_deg",
            t.paddle_tilt_deg,
            1.0,
            30.0,
        )?;
        nonempty(
            &t.plate_materials,
            "toggle-switch.plate_materials",
            &invalid,
        )?;
        nonempty(&t.wall_materials, "toggle-switch.wall_materials", &invalid)?;
        count("toggle-switch.gangs", t.gangs)?;
        if t.gangs.0 == 0 || t.gangs.1 > 3 {
            return Err(invalid(
                "toggle-switch.gangs",
                "must lie within [1, 3]".into(),
            ));
        }
        if t.paddle_width_m.1 >= t.plate_width_m.0 || t.paddle_height_m.1 >= t.plate_height_m.0 {
            return Err(invalid(
                "toggle-switch.paddle_width_m",
                "the largest paddle must fit on the smallest plate".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Version 3, the default before the derived grasp starts.
    const V3_SPEC_TOML: &str = include_str!("../../../config/scenes/v3.toml");

    #[test]
    fn shipped_spec_is_valid() {
        let spec = SceneSpec::from_toml_str(DEFAULT_SPEC_TOML, Path::new("default.toml"));
        assert!(spec.is_ok(), "{spec:?}");
    }

    #[test]
    fn design_imperfection_defaults() {
        let i = SceneSpec::default_spec().map(|s| s.imperfections);
        let Ok(i) = i else { panic!("default spec") };
        // Version 2 of the world (docs/simulation.md): these numbers are part of the benchmark.
        let expected = [
            ("camera_rotation_deg", 1.0),
            ("camera_translation_m", 0.003),
            ("grasp_center_offset_m", 0.002),
            ("push_tool_offset_m", 0.003),
            ("push_tool_tilt_deg", 2.0),
            ("depth_noise_base_m", 0.0005),
            ("depth_noise_quadratic", 0.012),
            ("depth_scale_bias", 0.01),
            ("metal_depth_dropout", 0.05),
            ("dark_depth_dropout", 0.015),
            ("base_translation_scale", 0.04),
            ("base_translation_dead_band_m", 0.003),
            ("base_rotation_scale", 0.05),
            ("base_rotation_dead_band_deg", 0.5),
            ("base_turn_slip_m_per_10deg", 0.002),
            ("heading_drift_deg_per_10cm", 0.5),
            ("lift_backlash_m", 0.002),
            ("lift_scale", 0.003),
            ("arm_backlash_m", 0.003),
            ("arm_scale", 0.005),
            ("arm_sag_per_m", 0.03),
            ("wrist_encoder_offset_deg", 0.5),
            ("wrist_backlash_deg", 0.25),
            ("click_noise_px", 3.0),
        ];
        assert_eq!(i.entries().to_vec(), expected.to_vec());
    }

    #[test]
    fn overrides_set_one_key_and_name_bad_ones() {
        let Ok(spec) = SceneSpec::default_spec() else {
            panic!("default spec")
        };
        let mut i = spec.imperfections.clone();
        assert!(i.set("camera_translation_m", 0.0).is_ok());
        assert_eq!(i.camera_translation_m, 0.0);
        assert_eq!(i.arm_sag_per_m, 0.03);
        let err = i.set("camera_shift", 0.0).err().map(|e| e.to_string());
        assert!(err.is_some_and(|e| e.contains("camera_shift")));
        let err = i.set("arm_scale", -1.0).err().map(|e| e.to_string());
        assert!(err.is_some_and(|e| e.contains("arm_scale")));
        let only = spec.imperfections.only("arm_sag_per_m").ok();
        let only = only.map(|o| o.entries().into_iter().filter(|(_, v)| *v != 0.0).count());
        assert_eq!(only, Some(1));
        assert!(ImperfectionSpec::none()
            .entries()
            .iter()
            .all(|(_, v)| *v == 0.0));
    }

    #[test]
    fn overrides_round_trip_through_a_scene_file() {
        let Ok(spec) = SceneSpec::default_spec() else {
            panic!("default spec")
        };
        let overrides =
            ImperfectionOverrides::parse("none", &["arm_sag_per_m=0.03".to_string()]).ok();
        let Some(overrides) = overrides else {
            panic!("parse")
        };
        let Ok(changed) = spec.clone().with_overrides(&overrides) else {
            panic!("apply")
        };
        assert_eq!(changed.imperfections.arm_sag_per_m, 0.03);
        assert_eq!(changed.imperfections.camera_translation_m, 0.0);
        let text = changed.to_toml_string().unwrap_or_default();
        let back = SceneSpec::from_toml_str(&text, Path::new("resolved.toml")).ok();
        assert_eq!(back, Some(changed));
        for bad in [["typo=1"], ["arm_scale"], ["arm_scale=-2"], ["arm_scale=x"]] {
            let bad: Vec<String> = bad.iter().map(|s| s.to_string()).collect();
            assert!(
                ImperfectionOverrides::parse("all", &bad).is_err(),
                "{bad:?}"
            );
        }
        assert!(ImperfectionOverrides::parse("some", &[]).is_err());
    }

    #[test]
    fn a_start_mean_goes_with_a_sigma_and_a_hinge_with_a_door() {
        // v3 has no hinged stances of its own, so the test adds them.
        let default = V3_SPEC_TOML;
        let with = |from: &str, to: &str| default.replacen(from, to, 1);
        let yaw = "surface_yaw_deg = { sigma = 6.0, clip = 15.0 }";
        let mean = with(
            yaw,
            "surface_yaw_deg = { mean = 5.0, sigma = 6.0, clip = 15.0 }",
        );
        let loaded = SceneSpec::from_toml_str(&mean, Path::new("mean.toml"));
        let Ok(loaded) = loaded else {
            panic!("{loaded:?}")
        };
        assert_eq!(loaded.knob_cabinet.start.surface_yaw_deg.max_abs(), 20.0);
        for (bad, key) in [
            (
                with(
                    yaw,
                    "surface_yaw_deg = { mean = 5.0, abs_min = 1.0, abs_max = 9.0 }",
                ),
                "knob-cabinet.start.surface_yaw_deg",
            ),
            (
                with(
                    yaw,
                    "surface_yaw_deg = { mean = 50.0, sigma = 6.0, clip = 15.0 }",
                ),
                "knob-cabinet.start.surface_yaw_deg",
            ),
        ] {
            let err = SceneSpec::from_toml_str(&bad, Path::new("bad.toml"))
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(err.contains(key), "{err}");
        }
        let stances = "\n[{f}.start.hinged.left]\ndistance_m = [0.4, 0.6]\n\
            surface_yaw_deg = { mean = 55.0, sigma = 8.0, clip = 20.0 }\n\
            [{f}.start.hinged.right]\ndistance_m = [0.3, 0.5]\n\
            surface_yaw_deg = { sigma = 8.0, clip = 20.0 }\n";
        let door = format!("{default}{}", stances.replace("{f}", "handle-cabinet"));
        let loaded = SceneSpec::from_toml_str(&door, Path::new("door.toml"));
        assert!(
            loaded.is_ok_and(|s| s.handle_cabinet.start.hinged.is_some()),
            "a door takes hinged stances"
        );
        let drawer = format!("{default}{}", stances.replace("{f}", "knob-drawer"));
        let err = SceneSpec::from_toml_str(&drawer, Path::new("drawer.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("knob-drawer.start.hinged"), "{err}");
    }

    #[test]
    fn every_shipped_scene_file_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenes");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            panic!("{}", dir.display())
        };
        let mut n = 0;
        for entry in entries.flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "toml") {
                let loaded = SceneSpec::load(&path);
                assert!(loaded.is_ok(), "{loaded:?}");
                n += 1;
            }
        }
        assert!(n >= 3, "{n} scene files");
    }

    #[test]
    fn v1_spec_is_valid_and_keeps_the_first_magnitudes() {
        let text = include_str!("../../../config/scenes/v1.toml");
        let spec = SceneSpec::from_toml_str(text, Path::new("v1.toml"));
        let Ok(spec) = spec else { panic!("{spec:?}") };
        assert_eq!(spec.imperfections.camera_translation_m, 0.002);
        assert_eq!(spec.imperfections.base_translation_scale, 0.03);
        assert_eq!(spec.imperfections.arm_backlash_m, 0.0);
    }

    #[test]
    fn v2_spec_is_v3_with_the_earlier_rocker() {
        let text = include_str!("../../../config/scenes/v2.toml");
        let spec = SceneSpec::from_toml_str(text, Path::new("v2.toml"));
        let Ok(mut spec) = spec else {
            panic!("{spec:?}")
        };
        assert!(!spec.toggle_switch.pushed_half_out);
        let v3 = SceneSpec::from_toml_str(V3_SPEC_TOML, Path::new("v3.toml"));
        let Ok(v3) = v3 else { panic!("{v3:?}") };
        assert!(v3.toggle_switch.pushed_half_out);
        spec.toggle_switch.pushed_half_out = true;
        assert_eq!(spec, v3, "v2.toml differs from v3.toml in the rocker only");
    }

    #[test]
    fn the_default_is_v3_with_the_grasp_starts_derived() {
        let v3 = SceneSpec::from_toml_str(V3_SPEC_TOML, Path::new("v3.toml"));
        let Ok(mut v3) = v3 else { panic!("{v3:?}") };
        let Ok(default) = SceneSpec::default_spec() else {
            panic!("the default spec")
        };
        for (derived, v3_start) in [
            (&default.knob_cabinet.start, &v3.knob_cabinet.start),
            (&default.knob_drawer.start, &v3.knob_drawer.start),
            (&default.handle_cabinet.start, &v3.handle_cabinet.start),
        ] {
            assert_ne!(derived, v3_start, "a grasp family's start is derived");
            assert_eq!(
                derived.arm_m,
                Some(Span(0.0, 0.0)),
                "MOSART hands over retracted"
            );
        }
        assert!(default.knob_cabinet.start.hinged.is_some());
        assert!(default.handle_cabinet.start.hinged.is_some());
        // A derived start hands over at the leg's distance with the wrist level.
        v3.knob_cabinet.distance_m = default.knob_cabinet.distance_m;
        v3.knob_cabinet.wrist_pitch_rad = default.knob_cabinet.wrist_pitch_rad;
        v3.knob_cabinet.start = default.knob_cabinet.start.clone();
        v3.knob_drawer.distance_m = default.knob_drawer.distance_m;
        v3.knob_drawer.wrist_pitch_rad = default.knob_drawer.wrist_pitch_rad;
        v3.knob_drawer.start = default.knob_drawer.start.clone();
        v3.handle_cabinet.distance_m = default.handle_cabinet.distance_m;
        v3.handle_cabinet.wrist_pitch_rad = default.handle_cabinet.wrist_pitch_rad;
        v3.handle_cabinet.start = default.handle_cabinet.start.clone();
        assert_eq!(
            v3, default,
            "the default differs from v3 in the grasp starts only"
        );
    }

    #[test]
    fn a_start_draw_must_be_well_formed() {
        let broken = V3_SPEC_TOML.replacen(
            "lateral_m = { sigma = 0.04, abs_min = 0.02, abs_max = 0.10 }",
            "lateral_m = { abs_min = 0.02 }",
            1,
        );
        assert_ne!(broken, V3_SPEC_TOML);
        let err = SceneSpec::from_toml_str(&broken, Path::new("x.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("knob-cabinet.start.lateral_m"), "{err}");
    }

    #[test]
    fn bad_specs_name_the_key() {
        let broken = DEFAULT_SPEC_TOML.replace(
            "knob_diameter_m = [0.015, 0.045]",
            "knob_diameter_m = [0.045, 0.015]",
        );
        let err = SceneSpec::from_toml_str(&broken, Path::new("x.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("knob-cabinet.knob_diameter_m"), "{err}");

        let unknown = DEFAULT_SPEC_TOML.replace("fps = 15.0", "fps = 15.0\nfsp = 3");
        let err = SceneSpec::from_toml_str(&unknown, Path::new("x.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("fsp"), "{err}");

        let missing = DEFAULT_SPEC_TOML.replace("rgb_noise = 2.0", "");
        let err = SceneSpec::from_toml_str(&missing, Path::new("x.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("rgb_noise"), "{err}");

        let err = SceneSpec::load(Path::new("/nonexistent/spec.toml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("/nonexistent/spec.toml"), "{err}");
    }
}
