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
    pub depth_noise_base_m: f64,
    pub depth_noise_quadratic: f64,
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
    pub base_translation_scale: f64,
    pub heading_drift_deg_per_10cm: f64,
    pub lift_backlash_m: f64,
    pub arm_sag_per_m: f64,
    pub wrist_encoder_offset_deg: f64,
    pub click_noise_px: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    pub arm_m: Span,
    pub lateral_m: Span,
    pub vertical_m: Span,
    pub surface_yaw_deg: Span,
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
    pub plate_width_m: Span,
    pub plate_height_m: Span,
    pub paddle_width_m: Span,
    pub paddle_height_m: Span,
    pub paddle_tilt_deg: Span,
    pub gangs: Count,
    pub plate_materials: Vec<MaterialKind>,
    pub wall_materials: Vec<MaterialKind>,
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
        let i = &self.imperfections;
        for (key, v) in [
            ("imperfections.camera_rotation_deg", i.camera_rotation_deg),
            ("imperfections.camera_translation_m", i.camera_translation_m),
            (
                "imperfections.base_translation_scale",
                i.base_translation_scale,
            ),
            (
                "imperfections.heading_drift_deg_per_10cm",
                i.heading_drift_deg_per_10cm,
            ),
            ("imperfections.lift_backlash_m", i.lift_backlash_m),
            ("imperfections.arm_sag_per_m", i.arm_sag_per_m),
            (
                "imperfections.wrist_encoder_offset_deg",
                i.wrist_encoder_offset_deg,
            ),
            ("imperfections.click_noise_px", i.click_noise_px),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(key, format!("{v} must be zero or positive")));
            }
        }
        span("start.arm_m", self.start.arm_m, 0.0, 0.52)?;
        span("start.lateral_m", self.start.lateral_m, -0.2, 0.2)?;
        span("start.vertical_m", self.start.vertical_m, -0.2, 0.2)?;
        span(
            "start.surface_yaw_deg",
            self.start.surface_yaw_deg,
            -60.0,
            60.0,
        )?;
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

    #[test]
    fn shipped_spec_is_valid() {
        let spec = SceneSpec::from_toml_str(DEFAULT_SPEC_TOML, Path::new("default.toml"));
        assert!(spec.is_ok(), "{spec:?}");
    }

    #[test]
    fn design_imperfection_defaults() {
        let i = SceneSpec::default_spec().map(|s| s.imperfections);
        let Ok(i) = i else { panic!("default spec") };
        assert_eq!(i.camera_rotation_deg, 1.0);
        assert_eq!(i.camera_translation_m, 0.002);
        assert_eq!(i.base_translation_scale, 0.03);
        assert_eq!(i.heading_drift_deg_per_10cm, 0.5);
        assert_eq!(i.lift_backlash_m, 0.002);
        assert_eq!(i.arm_sag_per_m, 0.015);
        assert_eq!(i.wrist_encoder_offset_deg, 0.5);
        assert_eq!(i.click_noise_px, 3.0);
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
