//! Kinematics of the Hello Robot Stretch RE2 (Dex Wrist 3, SG3 gripper) from its real URDF.
//!
//! - [`model`]: a generic URDF kinematic tree with forward kinematics for every link.
//! - [`stretch`]: the Stretch abstraction the rest of the project uses: a planar
//!   differential-drive base, lift, telescoping arm (the sum of four prismatic joints), the
//!   three wrist joints and the gripper, with RE2 joint and speed limits and an analytic
//!   Jacobian with respect to the commanded joints.
//!
//! Transforms are named `a_from_b`: they map a point expressed in frame `b` into frame `a`.

pub mod model;
pub mod stretch;

pub use model::{JointId, JointKind, LinkId, LoadUrdfError, RobotModel};
pub use stretch::{
    Dof, JointInputError, JointLimitError, LoadStretchError, Range, StretchJoints,
    StretchKinematics, StretchLimits, SERVO_DOFS,
};

/// The URDF of the Stretch RE2 with Dex Wrist 3 and SG3 gripper shipped under `assets/`.
pub const STRETCH_URDF_FILE: &str = "stretch_description_RE2V0_eoa_wrist_dw3_tool_sg3.urdf";

/// The folder holding the shipped URDF and meshes: `$SVM_ASSETS/stretch_urdf` when the
/// `SVM_ASSETS` variable is set, else the checkout's `assets/stretch_urdf`, found from the
/// executable or the working directory (`svm-paths`).
pub fn default_urdf_dir() -> std::path::PathBuf {
    match std::env::var_os("SVM_ASSETS") {
        Some(dir) => std::path::PathBuf::from(dir).join("stretch_urdf"),
        None => svm_paths::shipped("assets/stretch_urdf"),
    }
}

/// Path of the shipped Stretch URDF (see [`default_urdf_dir`]).
pub fn default_urdf_path() -> std::path::PathBuf {
    default_urdf_dir().join(STRETCH_URDF_FILE)
}
