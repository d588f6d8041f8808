//! A URDF kinematic tree and its forward kinematics.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// Index of a link in a [`RobotModel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LinkId(pub usize);

/// Index of a joint in a [`RobotModel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct JointId(pub usize);

/// The joint types the Stretch URDF uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Welded: no motion.
    Fixed,
    /// A hinge with limits.
    Revolute,
    /// A hinge without limits.
    Continuous,
    /// A slider along its axis.
    Prismatic,
}

/// Position and velocity limits as written in the URDF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UrdfLimit {
    /// Lowest position (m or rad).
    pub lower: f64,
    /// Highest position (m or rad).
    pub upper: f64,
    /// Speed limit (m/s or rad/s).
    pub velocity: f64,
}

/// One URDF joint.
#[derive(Clone, Debug)]
pub struct Joint {
    /// The URDF name.
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// The link it hangs from.
    pub parent: LinkId,
    /// The link it moves.
    pub child: LinkId,
    /// The joint frame at zero position, in the parent link's frame (`<origin>`).
    pub parent_from_joint: Isometry3<f64>,
    /// Motion axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// The URDF's limits, if it has any.
    pub limit: Option<UrdfLimit>,
}

/// A visual mesh of a link.
#[derive(Clone, Debug)]
pub struct Visual {
    /// The mesh file, resolved against the URDF's folder.
    pub mesh_path: PathBuf,
    /// The mesh's pose in its link's frame.
    pub link_from_mesh: Isometry3<f64>,
    /// The mesh's scale per axis.
    pub scale: Vector3<f64>,
}

/// One URDF link.
#[derive(Clone, Debug)]
pub struct Link {
    /// The URDF name.
    pub name: String,
    /// The joint it hangs from (`None` for the root).
    pub parent_joint: Option<JointId>,
    /// Its visual meshes.
    pub visuals: Vec<Visual>,
}

/// Why a URDF could not be loaded.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum LoadUrdfError {
    #[error("cannot read URDF {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot parse URDF {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("URDF {path}: joint `{joint}` refers to unknown link `{link}`")]
    UnknownLink {
        path: PathBuf,
        joint: String,
        link: String,
    },
    #[error("URDF {path}: link `{link}` has more than one parent joint")]
    TwoParents { path: PathBuf, link: String },
    #[error("URDF {path}: expected exactly one root link, found {roots:?}")]
    Root { path: PathBuf, roots: Vec<String> },
    #[error("URDF {path}: joint `{joint}` has unsupported type {kind}")]
    UnsupportedJoint {
        path: PathBuf,
        joint: String,
        kind: String,
    },
    #[error("URDF {path}: joint `{joint}` has a zero-length axis")]
    ZeroAxis { path: PathBuf, joint: String },
}

/// A kinematic tree parsed from a URDF file.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Every link, in URDF order.
    pub links: Vec<Link>,
    /// Every joint, in URDF order.
    pub joints: Vec<Joint>,
    /// Joints in an order where every parent link is placed before its children.
    order: Vec<JointId>,
    root: LinkId,
    link_by_name: HashMap<String, LinkId>,
    joint_by_name: HashMap<String, JointId>,
}

fn pose_to_isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    // URDF rpy is extrinsic X-Y-Z: R = Rz(yaw) * Ry(pitch) * Rx(roll), which is nalgebra's
    // `from_euler_angles(roll, pitch, yaw)`.
    let rotation = UnitQuaternion::from_euler_angles(pose.rpy[0], pose.rpy[1], pose.rpy[2]);
    Isometry3::from_parts(
        Translation3::new(pose.xyz[0], pose.xyz[1], pose.xyz[2]),
        rotation,
    )
}

impl RobotModel {
    /// Loads and checks a URDF file. Mesh paths are resolved against the file's folder.
    pub fn load(path: &Path) -> Result<Self, LoadUrdfError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadUrdfError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let base_dir = path.parent().unwrap_or(Path::new("."));
        Self::from_urdf_str(&text, base_dir, path)
    }

    /// Parses URDF text; `source` only names the file in errors.
    pub fn from_urdf_str(
        text: &str,
        base_dir: &Path,
        source: &Path,
    ) -> Result<Self, LoadUrdfError> {
        let path = source.to_path_buf();
        let robot = urdf_rs::read_from_string(text).map_err(|e| LoadUrdfError::Parse {
            path: path.clone(),
            message: e.to_string(),
        })?;

        let mut link_by_name = HashMap::new();
        let mut links = Vec::with_capacity(robot.links.len());
        for (i, link) in robot.links.iter().enumerate() {
            link_by_name.insert(link.name.clone(), LinkId(i));
            let visuals = link
                .visual
                .iter()
                .filter_map(|v| match &v.geometry {
                    urdf_rs::Geometry::Mesh { filename, scale } => {
                        let scale = scale.map(|s| Vector3::new(s[0], s[1], s[2]));
                        Some(Visual {
                            mesh_path: base_dir.join(filename.trim_start_matches("package://")),
                            link_from_mesh: pose_to_isometry(&v.origin),
                            scale: scale.unwrap_or(Vector3::new(1.0, 1.0, 1.0)),
                        })
                    }
                    _ => None,
                })
                .collect();
            links.push(Link {
                name: link.name.clone(),
                parent_joint: None,
                visuals,
            });
        }

        let mut joints = Vec::with_capacity(robot.joints.len());
        let mut joint_by_name = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            let find = |name: &str| {
                link_by_name
                    .get(name)
                    .copied()
                    .ok_or_else(|| LoadUrdfError::UnknownLink {
                        path: path.clone(),
                        joint: j.name.clone(),
                        link: name.to_string(),
                    })
            };
            let parent = find(&j.parent.link)?;
            let child = find(&j.child.link)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(LoadUrdfError::UnsupportedJoint {
                        path,
                        joint: j.name.clone(),
                        kind: format!("{other:?}"),
                    })
                }
            };
            let axis_v = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let axis = match kind {
                // Fixed joints in the Stretch URDF carry `axis xyz="0 0 0"`; it is never used.
                JointKind::Fixed => Vector3::z_axis(),
                _ => Unit::try_new(axis_v, 1e-12).ok_or_else(|| LoadUrdfError::ZeroAxis {
                    path: path.clone(),
                    joint: j.name.clone(),
                })?,
            };
            let limit = match kind {
                JointKind::Revolute | JointKind::Prismatic => Some(UrdfLimit {
                    lower: j.limit.lower,
                    upper: j.limit.upper,
                    velocity: j.limit.velocity,
                }),
                _ => None,
            };
            if links[child.0].parent_joint.is_some() {
                return Err(LoadUrdfError::TwoParents {
                    path,
                    link: j.child.link.clone(),
                });
            }
            links[child.0].parent_joint = Some(JointId(i));
            joint_by_name.insert(j.name.clone(), JointId(i));
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                parent_from_joint: pose_to_isometry(&j.origin),
                axis,
                limit,
            });
        }

        let roots: Vec<LinkId> = (0..links.len())
            .filter(|&i| links[i].parent_joint.is_none())
            .map(LinkId)
            .collect();
        let [root] = roots[..] else {
            return Err(LoadUrdfError::Root {
                path,
                roots: roots.iter().map(|l| links[l.0].name.clone()).collect(),
            });
        };

        // Breadth-first from the root gives an order in which parents come first.
        let mut order = Vec::with_capacity(joints.len());
        let mut frontier = vec![root];
        while let Some(link) = frontier.pop() {
            for (i, j) in joints.iter().enumerate() {
                if j.parent == link {
                    order.push(JointId(i));
                    frontier.push(j.child);
                }
            }
        }

        Ok(Self {
            links,
            joints,
            order,
            root,
            link_by_name,
            joint_by_name,
        })
    }

    /// How many links the model has (ids are `0..link_count()`).
    pub fn link_count(&self) -> usize {
        self.links.len()
    }

    /// The link no joint moves.
    pub fn root(&self) -> LinkId {
        self.root
    }

    /// The link named `name`.
    pub fn link_id(&self, name: &str) -> Option<LinkId> {
        self.link_by_name.get(name).copied()
    }

    /// The joint named `name`.
    pub fn joint_id(&self, name: &str) -> Option<JointId> {
        self.joint_by_name.get(name).copied()
    }

    /// A link by id.
    pub fn link(&self, id: LinkId) -> &Link {
        &self.links[id.0]
    }

    /// A joint by id.
    pub fn joint(&self, id: JointId) -> &Joint {
        &self.joints[id.0]
    }

    /// The movable joints (revolute, continuous, prismatic).
    pub fn movable_joints(&self) -> impl Iterator<Item = (JointId, &Joint)> {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.kind != JointKind::Fixed)
            .map(|(i, j)| (JointId(i), j))
    }

    /// The motion of joint `id` at position `q`, in its joint frame.
    pub fn joint_motion(&self, id: JointId, q: f64) -> Isometry3<f64> {
        let joint = &self.joints[id.0];
        match joint.kind {
            JointKind::Fixed => Isometry3::identity(),
            JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&joint.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(joint.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
        }
    }

    /// Forward kinematics: `root_from_link` for every link, indexed by [`LinkId`].
    ///
    /// `positions` is indexed by [`JointId`] (entries of fixed joints are ignored).
    /// `offsets` are extra transforms post-multiplied after a joint's motion, expressed in the
    /// child link's frame; the simulator uses them for calibration error and arm sag.
    pub fn forward_kinematics(
        &self,
        positions: &[f64],
        offsets: &[(JointId, Isometry3<f64>)],
        root_from_link: &mut Vec<Isometry3<f64>>,
    ) {
        root_from_link.clear();
        root_from_link.resize(self.links.len(), Isometry3::identity());
        for &id in &self.order {
            let joint = &self.joints[id.0];
            let q = positions.get(id.0).copied().unwrap_or(0.0);
            let mut pose =
                root_from_link[joint.parent.0] * joint.parent_from_joint * self.joint_motion(id, q);
            for (_, offset) in offsets.iter().filter(|(j, _)| *j == id) {
                pose *= offset;
            }
            root_from_link[joint.child.0] = pose;
        }
    }

    /// The joints from the root down to `link`, root first.
    pub fn chain_to(&self, link: LinkId) -> Vec<JointId> {
        let mut chain = Vec::new();
        let mut current = link;
        while let Some(j) = self.links[current.0].parent_joint {
            chain.push(j);
            current = self.joints[j.0].parent;
        }
        chain.reverse();
        chain
    }
}
