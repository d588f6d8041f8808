//! Solid primitives of the scenes: signed distances for contact, triangles for rendering.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

/// A primitive in its own frame (boxes centred on the origin; cylinders along z).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Shape {
    /// A box.
    Box {
        /// Half-extents per axis (m).
        half: [f64; 3],
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half its length (m).
        half_height: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
}

/// What a solid is in the task, for evaluation and labels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Role {
    /// Furniture, walls, floor.
    Static,
    /// Part of the target object (the knob, handle, button, book, paddle).
    Target,
    /// A look-alike that is not the target (another knob, handle, button).
    Distractor,
}

/// A placed primitive with a material.
#[derive(Clone, Debug, Serialize)]
pub struct Solid {
    /// Its shape in its own frame.
    pub shape: Shape,
    /// Its pose.
    #[serde(skip)]
    pub odom_from_solid: Isometry3<f64>,
    /// Its material, an index into the scene's materials.
    pub material: usize,
    /// What it is to the task.
    pub role: Role,
    /// Solids of one object (a knob's stem and cap) share an object id.
    pub object: usize,
}

impl Solid {
    /// Signed distance from `p` (odom) to the surface: negative inside.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let q = self.odom_from_solid.inverse_transform_point(p);
        match self.shape {
            Shape::Box { half } => {
                let d = Vector3::new(
                    q.x.abs() - half[0],
                    q.y.abs() - half[1],
                    q.z.abs() - half[2],
                );
                let outside = Vector3::new(d.x.max(0.0), d.y.max(0.0), d.z.max(0.0)).norm();
                outside + d.x.max(d.y).max(d.z).min(0.0)
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let dr = (q.x * q.x + q.y * q.y).sqrt() - radius;
                let dz = q.z.abs() - half_height;
                let outside = (dr.max(0.0).powi(2) + dz.max(0.0).powi(2)).sqrt();
                outside + dr.max(dz).min(0.0)
            }
            Shape::Sphere { radius } => q.coords.norm() - radius,
        }
    }

    /// Appends this solid's surface as triangles in odom.
    pub fn tessellate(&self, solid_index: u32, out: &mut TriangleSoup) {
        let t = &self.odom_from_solid;
        let mut tri = |a: Point3<f64>, b: Point3<f64>, c: Point3<f64>, na, nb, nc| {
            out.push([t * a, t * b, t * c], [t * na, t * nb, t * nc], solid_index);
        };
        match self.shape {
            Shape::Box { half } => {
                let [hx, hy, hz] = half;
                // Each face: normal axis, sign, and the two in-plane axes.
                for axis in 0..3 {
                    for sign in [-1.0, 1.0] {
                        let mut n = Vector3::zeros();
                        n[axis] = sign;
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let h = [hx, hy, hz];
                        let corner = |su: f64, sv: f64| {
                            let mut p = Point3::origin();
                            p[axis] = sign * h[axis];
                            p[u] = su * h[u];
                            p[v] = sv * h[v];
                            p
                        };
                        let (a, b, c, d) = (
                            corner(-1.0, -1.0),
                            corner(1.0, -1.0),
                            corner(1.0, 1.0),
                            corner(-1.0, 1.0),
                        );
                        tri(a, b, c, n, n, n);
                        tri(a, c, d, n, n, n);
                    }
                }
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let segments = 32;
                let ring = |i: usize| {
                    let a = i as f64 / segments as f64 * std::f64::consts::TAU;
                    (a.cos(), a.sin())
                };
                let top = Point3::new(0.0, 0.0, half_height);
                let bottom = Point3::new(0.0, 0.0, -half_height);
                for i in 0..segments {
                    let (c0, s0) = ring(i);
                    let (c1, s1) = ring(i + 1);
                    let p0t = Point3::new(radius * c0, radius * s0, half_height);
                    let p1t = Point3::new(radius * c1, radius * s1, half_height);
                    let p0b = Point3::new(radius * c0, radius * s0, -half_height);
                    let p1b = Point3::new(radius * c1, radius * s1, -half_height);
                    let n0 = Vector3::new(c0, s0, 0.0);
                    let n1 = Vector3::new(c1, s1, 0.0);
                    tri(p0b, p1b, p1t, n0, n1, n1);
                    tri(p0b, p1t, p0t, n0, n1, n0);
                    let up = Vector3::z();
                    tri(top, p0t, p1t, up, up, up);
                    tri(bottom, p1b, p0b, -up, -up, -up);
                }
            }
            Shape::Sphere { radius } => {
                let (stacks, slices) = (12, 24);
                let point = |i: usize, k: usize| {
                    let theta = std::f64::consts::PI * i as f64 / stacks as f64;
                    let phi = std::f64::consts::TAU * k as f64 / slices as f64;
                    let n = Vector3::new(
                        theta.sin() * phi.cos(),
                        theta.sin() * phi.sin(),
                        theta.cos(),
                    );
                    (Point3::from(n * radius), n)
                };
                for i in 0..stacks {
                    for k in 0..slices {
                        let (a, na) = point(i, k);
                        let (b, nb) = point(i + 1, k);
                        let (c, nc) = point(i + 1, k + 1);
                        let (d, nd) = point(i, k + 1);
                        if i != stacks - 1 {
                            tri(a, b, c, na, nb, nc);
                        }
                        if i != 0 {
                            tri(a, c, d, na, nc, nd);
                        }
                    }
                }
            }
        }
    }
}

/// Triangles with per-vertex normals and the index of the solid (or robot part) they belong to.
#[derive(Clone, Debug, Default)]
pub struct TriangleSoup {
    /// Each triangle's three vertices.
    pub vertices: Vec<[Point3<f32>; 3]>,
    /// Each vertex's normal.
    pub normals: Vec<[Vector3<f32>; 3]>,
    /// Each triangle's owner (a solid's index or a robot part).
    pub owner: Vec<u32>,
}

impl TriangleSoup {
    /// Adds a triangle.
    pub fn push(&mut self, v: [Point3<f64>; 3], n: [Vector3<f64>; 3], owner: u32) {
        self.vertices.push(v.map(|p| p.cast::<f32>()));
        self.normals.push(n.map(|x| x.cast::<f32>()));
        self.owner.push(owner);
    }

    /// Triangles.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// Whether there is no triangle.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    fn solid(shape: Shape) -> Solid {
        Solid {
            shape,
            odom_from_solid: Isometry3::from_parts(
                Translation3::new(1.0, 2.0, 3.0),
                nalgebra::UnitQuaternion::identity(),
            ),
            material: 0,
            role: Role::Static,
            object: 0,
        }
    }

    #[test]
    fn signed_distances() {
        let b = solid(Shape::Box {
            half: [0.1, 0.2, 0.3],
        });
        assert!((b.signed_distance(&Point3::new(1.0, 2.0, 3.5)) - 0.2).abs() < 1e-12);
        assert!((b.signed_distance(&Point3::new(1.0, 2.0, 3.0)) + 0.1).abs() < 1e-12);
        let c = solid(Shape::Cylinder {
            radius: 0.05,
            half_height: 0.1,
        });
        assert!((c.signed_distance(&Point3::new(1.2, 2.0, 3.0)) - 0.15).abs() < 1e-12);
        let s = solid(Shape::Sphere { radius: 0.5 });
        assert!((s.signed_distance(&Point3::new(1.0, 2.0, 4.0)) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn tessellation_counts() {
        let mut soup = TriangleSoup::default();
        solid(Shape::Box {
            half: [0.1, 0.2, 0.3],
        })
        .tessellate(0, &mut soup);
        assert_eq!(soup.len(), 12);
        // Every box vertex lies on the surface.
        let b = solid(Shape::Box {
            half: [0.1, 0.2, 0.3],
        });
        for tri in &soup.vertices {
            for p in tri {
                assert!(b.signed_distance(&p.cast::<f64>()).abs() < 1e-6);
            }
        }
    }
}
