//! URDF loading: a robot description's text becomes a [`RobotModel`] and its [`RobotGeometry`].
//!
//! Supported: `<link>` with any number of `<visual>` and `<collision>` elements (`<origin>`,
//! `<geometry>` with `<box>`, `<cylinder>`, `<sphere>`, `<capsule>` — an SDF/Drake extension —
//! or `<mesh filename scale>`, kept as a [`MeshReference`] for the caller to resolve), materials
//! (global or inline `<color rgba>`), and `<joint>` of type revolute, continuous, prismatic or
//! fixed with `<origin>`, `<parent>`, `<child>`, `<axis>` (default x, as the URDF spec says) and
//! `<limit lower upper velocity>` (required for revolute and prismatic joints). Everything else
//! (`<inertial>`, `<transmission>`, `<gazebo>`, `<mimic>`, `<safety_controller>`, `<dynamics>`, other
//! namespaces) is ignored; xacro must be expanded first. Links and joints keep the file's order,
//! so the configuration variables are the moving joints in file order. Ignored collision pairs
//! are the joints' parent–child pairs. Errors name the line, the element and what is wrong.

use std::collections::HashMap;

use glam::{DAffine3, DVec3};
use roxmltree::{Document, Node};
use thiserror::Error;

use super::geometry::{
    CollisionShape, Geometry, LinkGeometry, MeshReference, RobotGeometry, VisualShape,
};
use super::{Joint, JointLimits, Link, RobotError, RobotModel, origin_from_xyz_rpy};
use crate::mesh::{DEFAULT_MESH_COLOR, Rgba};

/// Why a URDF text could not be loaded. `line` is 1-based.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UrdfError {
    /// The text is not well-formed XML.
    #[error("line {line}, column {column}: not valid XML: {message}")]
    Xml {
        /// Line of the problem.
        line: u32,
        /// Column of the problem.
        column: u32,
        /// The XML parser's description.
        message: String,
    },
    /// The root element is not `<robot>`.
    #[error("line {line}: the root element is <{found}>, a URDF needs <robot>")]
    NotARobot {
        /// Line of the root element.
        line: u32,
        /// Its tag name.
        found: String,
    },
    /// A required attribute is missing.
    #[error("line {line}: {element} has no '{attribute}' attribute")]
    MissingAttribute {
        /// Line of the element.
        line: u32,
        /// The element, e.g. `<joint name="elbow">`.
        element: String,
        /// The attribute.
        attribute: &'static str,
    },
    /// A required child element is missing.
    #[error("line {line}: {element} has no <{child}> element")]
    MissingElement {
        /// Line of the parent element.
        line: u32,
        /// The element, e.g. `<joint name="elbow">`.
        element: String,
        /// The missing child's tag.
        child: &'static str,
    },
    /// An attribute does not hold the number(s) expected.
    #[error("line {line}: {element} attribute '{attribute}' = \"{value}\": {expected}")]
    BadNumber {
        /// Line of the element.
        line: u32,
        /// The element.
        element: String,
        /// The attribute.
        attribute: String,
        /// Its text.
        value: String,
        /// What was expected, e.g. "expected 3 finite numbers".
        expected: String,
    },
    /// A value is out of its range (negative radius, lower limit above upper, zero axis...).
    #[error("line {line}: {element}: {detail}")]
    InvalidValue {
        /// Line of the element.
        line: u32,
        /// The element.
        element: String,
        /// What is wrong.
        detail: String,
    },
    /// A joint type the URDF spec does not know.
    #[error(
        "line {line}: joint '{joint}' has unknown type '{kind}' (expected revolute, continuous, prismatic or fixed)"
    )]
    UnknownJointType {
        /// Line of the joint.
        line: u32,
        /// The joint's name.
        joint: String,
        /// The type given.
        kind: String,
    },
    /// A URDF joint type this loader does not support (`floating`, `planar`).
    #[error(
        "line {line}: joint '{joint}' is of type '{kind}', which is not supported (only revolute, continuous, prismatic and fixed)"
    )]
    UnsupportedJointType {
        /// Line of the joint.
        line: u32,
        /// The joint's name.
        joint: String,
        /// The type given.
        kind: String,
    },
    /// A `<geometry>` without a known shape element.
    #[error(
        "line {line}: <geometry> holds no box, cylinder, sphere, capsule or mesh{}",
        found.as_ref().map(|tag| format!(" (found <{tag}>)")).unwrap_or_default()
    )]
    UnknownGeometry {
        /// Line of the `<geometry>`.
        line: u32,
        /// The first child element found, if any.
        found: Option<String>,
    },
    /// Two links have the same name.
    #[error("line {line}: a second link is named '{name}' (first on line {first_line})")]
    DuplicateLink {
        /// Line of the second link.
        line: u32,
        /// The name.
        name: String,
        /// Line of the first one.
        first_line: u32,
    },
    /// Two joints have the same name.
    #[error("line {line}: a second joint is named '{name}' (first on line {first_line})")]
    DuplicateJoint {
        /// Line of the second joint.
        line: u32,
        /// The name.
        name: String,
        /// Line of the first one.
        first_line: u32,
    },
    /// A joint names a parent or child link that does not exist.
    #[error("line {line}: joint '{joint}' names {role} link '{link}', which is not defined")]
    UnknownLink {
        /// Line of the joint.
        line: u32,
        /// The joint's name.
        joint: String,
        /// `"parent"` or `"child"`.
        role: &'static str,
        /// The missing link's name.
        link: String,
    },
    /// A link is the child of two joints.
    #[error(
        "line {line}: joint '{joint}' makes link '{link}' a child a second time (it is already the child of joint '{first_joint}')"
    )]
    SecondParent {
        /// Line of the second joint.
        line: u32,
        /// The second joint's name.
        joint: String,
        /// The link.
        link: String,
        /// The joint that made it a child first.
        first_joint: String,
    },
    /// The joints form a loop.
    #[error("line {line}: the joints form a cycle: {}", joints.join(" -> "))]
    Cycle {
        /// Line of the first joint of the cycle.
        line: u32,
        /// The joints around the cycle.
        joints: Vec<String>,
    },
    /// The links do not hang from one root.
    #[error("the links form {} separate trees, rooted at {}; a URDF needs one", roots.len(), roots.join(", "))]
    SeveralRoots {
        /// The root links' names.
        roots: Vec<String>,
    },
    /// The robot has no links.
    #[error("line {line}: <robot> has no <link>")]
    NoLinks {
        /// Line of `<robot>`.
        line: u32,
    },
    /// The model was refused for another reason.
    #[error("robot model: {0}")]
    Robot(#[from] RobotError),
}

impl RobotModel {
    /// Loads a URDF text (see [`crate::robot::urdf`]): the kinematic model and the links' shapes.
    pub fn from_urdf(text: &str) -> Result<(RobotModel, RobotGeometry), UrdfError> {
        parse(text)
    }
}

/// Loads a URDF text into a model and its geometry (the same as [`RobotModel::from_urdf`]).
pub fn parse(text: &str) -> Result<(RobotModel, RobotGeometry), UrdfError> {
    let document = Document::parse(text).map_err(|error| {
        let position = error.pos();
        UrdfError::Xml {
            line: position.row,
            column: position.col,
            message: error.to_string(),
        }
    })?;
    Parser {
        document: &document,
    }
    .robot()
}

struct Parser<'a, 'input> {
    document: &'a Document<'input>,
}

/// A joint as read, before link names are resolved.
struct RawJoint {
    line: u32,
    name: String,
    parent: String,
    child: String,
    build: Box<dyn Fn(usize, usize) -> Joint>,
}

impl<'a, 'input> Parser<'a, 'input> {
    fn line(&self, node: Node) -> u32 {
        self.document.text_pos_at(node.range().start).row
    }

    /// How errors name an element: `<joint name="elbow">` or `<origin>`.
    fn describe(node: Node) -> String {
        let tag = node.tag_name().name();
        match node.attribute("name") {
            Some(name) => format!("<{tag} name=\"{name}\">"),
            None => format!("<{tag}>"),
        }
    }

    fn required<'n, 'i: 'n>(
        &self,
        node: Node<'n, 'i>,
        attribute: &'static str,
    ) -> Result<&'n str, UrdfError> {
        node.attribute(attribute)
            .ok_or_else(|| UrdfError::MissingAttribute {
                line: self.line(node),
                element: Self::describe(node),
                attribute,
            })
    }

    fn child<'n, 'i: 'n>(node: Node<'n, 'i>, tag: &str) -> Option<Node<'n, 'i>> {
        node.children()
            .find(|child| child.is_element() && child.tag_name().name() == tag)
    }

    fn numbers<const N: usize>(
        &self,
        node: Node,
        attribute: &str,
    ) -> Result<Option<[f64; N]>, UrdfError> {
        let Some(value) = node.attribute(attribute) else {
            return Ok(None);
        };
        let bad = || UrdfError::BadNumber {
            line: self.line(node),
            element: Self::describe(node),
            attribute: attribute.to_string(),
            value: value.to_string(),
            expected: if N == 1 {
                "expected a finite number".to_string()
            } else {
                format!("expected {N} finite numbers separated by spaces")
            },
        };
        let mut out = [0.0; N];
        let mut parts = value.split_whitespace();
        for slot in &mut out {
            let number: f64 = parts.next().ok_or_else(bad)?.parse().map_err(|_| bad())?;
            if !number.is_finite() {
                return Err(bad());
            }
            *slot = number;
        }
        if parts.next().is_some() {
            return Err(bad());
        }
        Ok(Some(out))
    }

    fn number(&self, node: Node, attribute: &str) -> Result<Option<f64>, UrdfError> {
        Ok(self.numbers::<1>(node, attribute)?.map(|[x]| x))
    }

    fn required_number(&self, node: Node, attribute: &'static str) -> Result<f64, UrdfError> {
        self.required(node, attribute)?;
        self.number(node, attribute)?
            .ok_or_else(|| UrdfError::MissingAttribute {
                line: self.line(node),
                element: Self::describe(node),
                attribute,
            })
    }

    /// The `<origin>` child of `node` as `parent_from_element` (identity when absent).
    fn origin(&self, node: Node) -> Result<DAffine3, UrdfError> {
        let Some(origin) = Self::child(node, "origin") else {
            return Ok(DAffine3::IDENTITY);
        };
        let xyz = self.numbers::<3>(origin, "xyz")?.unwrap_or([0.0; 3]);
        let rpy = self.numbers::<3>(origin, "rpy")?.unwrap_or([0.0; 3]);
        Ok(origin_from_xyz_rpy(xyz, rpy))
    }

    fn robot(&self) -> Result<(RobotModel, RobotGeometry), UrdfError> {
        let root = self.document.root_element();
        if root.tag_name().name() != "robot" {
            return Err(UrdfError::NotARobot {
                line: self.line(root),
                found: root.tag_name().name().to_string(),
            });
        }
        let name = self.required(root, "name")?;
        let elements = || root.children().filter(Node::is_element);

        let mut materials: HashMap<String, Rgba> = HashMap::new();
        for material in elements().filter(|n| n.tag_name().name() == "material") {
            let material_name = self.required(material, "name")?;
            if let Some(color) = self.color(material)? {
                materials.insert(material_name.to_string(), color);
            }
        }

        let mut links = Vec::new();
        let mut link_lines: HashMap<String, (usize, u32)> = HashMap::new();
        let mut geometry = Vec::new();
        for link in elements().filter(|n| n.tag_name().name() == "link") {
            let link_name = self.required(link, "name")?;
            let line = self.line(link);
            if let Some(&(_, first_line)) = link_lines.get(link_name) {
                return Err(UrdfError::DuplicateLink {
                    line,
                    name: link_name.to_string(),
                    first_line,
                });
            }
            link_lines.insert(link_name.to_string(), (links.len(), line));
            links.push(Link::new(link_name));
            geometry.push(self.link_geometry(link, &mut materials)?);
        }
        if links.is_empty() {
            return Err(UrdfError::NoLinks {
                line: self.line(root),
            });
        }

        let mut raw_joints = Vec::new();
        let mut joint_lines: HashMap<String, u32> = HashMap::new();
        for joint in elements().filter(|n| n.tag_name().name() == "joint") {
            let raw = self.joint(joint)?;
            if let Some(&first_line) = joint_lines.get(&raw.name) {
                return Err(UrdfError::DuplicateJoint {
                    line: raw.line,
                    name: raw.name,
                    first_line,
                });
            }
            joint_lines.insert(raw.name.clone(), raw.line);
            raw_joints.push(raw);
        }

        // Resolve link names and check the tree, for messages that name lines and joints.
        let resolve = |raw: &RawJoint, role: &'static str, link: &str| {
            link_lines
                .get(link)
                .map(|&(index, _)| index)
                .ok_or_else(|| UrdfError::UnknownLink {
                    line: raw.line,
                    joint: raw.name.clone(),
                    role,
                    link: link.to_string(),
                })
        };
        let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
        let mut ends = Vec::with_capacity(raw_joints.len());
        for (j, raw) in raw_joints.iter().enumerate() {
            let parent = resolve(raw, "parent", &raw.parent)?;
            let child = resolve(raw, "child", &raw.child)?;
            if parent == child {
                return Err(UrdfError::InvalidValue {
                    line: raw.line,
                    element: format!("<joint name=\"{}\">", raw.name),
                    detail: format!("parent and child are the same link '{}'", raw.child),
                });
            }
            if let Some(first) = parent_joint[child] {
                return Err(UrdfError::SecondParent {
                    line: raw.line,
                    joint: raw.name.clone(),
                    link: raw.child.clone(),
                    first_joint: raw_joints[first].name.clone(),
                });
            }
            parent_joint[child] = Some(j);
            ends.push((parent, child));
        }
        // Walk up from every link: coming back to a link means a cycle.
        for start in 0..links.len() {
            let mut seen = vec![false; links.len()];
            let mut path = Vec::new();
            let mut link = start;
            while let Some(j) = parent_joint[link] {
                if seen[link] {
                    let from = path.iter().position(|&p| p == j).unwrap_or(0);
                    let cycle: Vec<usize> = path[from..].iter().rev().copied().collect();
                    let line = cycle.iter().map(|&c| raw_joints[c].line).min().unwrap_or(0);
                    return Err(UrdfError::Cycle {
                        line,
                        joints: cycle.iter().map(|&c| raw_joints[c].name.clone()).collect(),
                    });
                }
                seen[link] = true;
                path.push(j);
                link = ends[j].0;
            }
        }
        let roots: Vec<String> = (0..links.len())
            .filter(|&l| parent_joint[l].is_none())
            .map(|l| links[l].name.clone())
            .collect();
        if roots.len() > 1 {
            return Err(UrdfError::SeveralRoots { roots });
        }

        let joints: Vec<Joint> = raw_joints
            .iter()
            .zip(&ends)
            .map(|(raw, &(parent, child))| (raw.build)(parent, child))
            .collect();
        let robot = RobotModel::new(name, links, joints)?;
        let ignored_pairs = RobotGeometry::adjacent_pairs(&robot);
        Ok((
            robot,
            RobotGeometry {
                links: geometry,
                ignored_pairs,
            },
        ))
    }

    /// The `<color rgba>` child of a `<material>`, clamped into [0, 1].
    fn color(&self, material: Node) -> Result<Option<Rgba>, UrdfError> {
        let Some(color) = Self::child(material, "color") else {
            return Ok(None);
        };
        Ok(self
            .numbers::<4>(color, "rgba")?
            .map(|rgba| Rgba(rgba.map(|c| c as f32)).clamped()))
    }

    fn link_geometry(
        &self,
        link: Node,
        materials: &mut HashMap<String, Rgba>,
    ) -> Result<LinkGeometry, UrdfError> {
        let mut out = LinkGeometry::default();
        for element in link.children().filter(Node::is_element) {
            match element.tag_name().name() {
                "visual" => {
                    let mut color = DEFAULT_MESH_COLOR;
                    if let Some(material) = Self::child(element, "material") {
                        if let Some(inline) = self.color(material)? {
                            color = inline;
                            if let Some(name) = material.attribute("name") {
                                materials.entry(name.to_string()).or_insert(inline);
                            }
                        } else if let Some(named) = material
                            .attribute("name")
                            .and_then(|name| materials.get(name))
                        {
                            color = *named;
                        }
                    }
                    out.visual.push(VisualShape {
                        link_from_shape: self.origin(element)?,
                        geometry: self.geometry(element)?,
                        color,
                    });
                }
                "collision" => {
                    out.collision.push(CollisionShape::new(
                        self.origin(element)?,
                        self.geometry(element)?,
                    ));
                }
                _ => {}
            }
        }
        Ok(out)
    }

    fn geometry(&self, element: Node) -> Result<Geometry, UrdfError> {
        let holder = Self::child(element, "geometry").ok_or_else(|| UrdfError::MissingElement {
            line: self.line(element),
            element: Self::describe(element),
            child: "geometry",
        })?;
        let Some(shape) = holder.children().find(Node::is_element) else {
            return Err(UrdfError::UnknownGeometry {
                line: self.line(holder),
                found: None,
            });
        };
        let geometry = match shape.tag_name().name() {
            "box" => {
                let size = self.numbers::<3>(shape, "size")?.ok_or_else(|| {
                    UrdfError::MissingAttribute {
                        line: self.line(shape),
                        element: "<box>".into(),
                        attribute: "size",
                    }
                })?;
                Geometry::Box {
                    size: DVec3::from_array(size),
                }
            }
            "cylinder" => Geometry::Cylinder {
                radius: self.required_number(shape, "radius")?,
                length: self.required_number(shape, "length")?,
            },
            "sphere" => Geometry::Sphere {
                radius: self.required_number(shape, "radius")?,
            },
            "capsule" => Geometry::Capsule {
                radius: self.required_number(shape, "radius")?,
                length: self.required_number(shape, "length")?,
            },
            "mesh" => Geometry::Mesh(MeshReference {
                filename: self.required(shape, "filename")?.to_string(),
                scale: DVec3::from_array(self.numbers::<3>(shape, "scale")?.unwrap_or([1.0; 3])),
            }),
            other => {
                return Err(UrdfError::UnknownGeometry {
                    line: self.line(holder),
                    found: Some(other.to_string()),
                });
            }
        };
        if let Some(detail) = geometry.problem() {
            return Err(UrdfError::InvalidValue {
                line: self.line(shape),
                element: Self::describe(shape),
                detail,
            });
        }
        Ok(geometry)
    }

    fn joint(&self, joint: Node) -> Result<RawJoint, UrdfError> {
        let name = self.required(joint, "name")?.to_string();
        let kind = self.required(joint, "type")?;
        let line = self.line(joint);
        let element = Self::describe(joint);
        let link_of = |tag: &'static str| -> Result<String, UrdfError> {
            let node = Self::child(joint, tag).ok_or_else(|| UrdfError::MissingElement {
                line,
                element: element.clone(),
                child: tag,
            })?;
            Ok(self.required(node, "link")?.to_string())
        };
        let parent = link_of("parent")?;
        let child = link_of("child")?;
        let origin = self.origin(joint)?;
        let axis = match Self::child(joint, "axis") {
            Some(axis) => self
                .numbers::<3>(axis, "xyz")?
                .map_or(DVec3::X, DVec3::from_array),
            None => DVec3::X,
        };
        let limit = Self::child(joint, "limit");
        let invalid = |detail: String| UrdfError::InvalidValue {
            line,
            element: element.clone(),
            detail,
        };
        if kind != "fixed" && axis.length() < 1e-9 {
            return Err(invalid("the <axis> is the zero vector".into()));
        }
        // Position limits (revolute, prismatic) and the velocity limit (any moving joint).
        let limits = |required: bool| -> Result<JointLimits, UrdfError> {
            let Some(limit) = limit else {
                if required {
                    return Err(UrdfError::MissingElement {
                        line,
                        element: element.clone(),
                        child: "limit",
                    });
                }
                return Ok(JointLimits::new(0.0, 0.0, 0.0));
            };
            let lower = self.number(limit, "lower")?.unwrap_or(0.0);
            let upper = self.number(limit, "upper")?.unwrap_or(0.0);
            let velocity = if required {
                self.required_number(limit, "velocity")?
            } else {
                self.number(limit, "velocity")?.unwrap_or(0.0)
            };
            if required && lower > upper {
                return Err(invalid(format!(
                    "lower limit {lower} is above upper limit {upper}"
                )));
            }
            if velocity < 0.0 {
                return Err(invalid(format!("velocity limit {velocity} is negative")));
            }
            Ok(JointLimits::new(lower, upper, velocity))
        };
        let joint_name = name.clone();
        let build: Box<dyn Fn(usize, usize) -> Joint> = match kind {
            "revolute" => {
                let limits = limits(true)?;
                Box::new(move |p, c| {
                    Joint::revolute(joint_name.clone(), p, c, origin, axis, limits)
                })
            }
            "prismatic" => {
                let limits = limits(true)?;
                Box::new(move |p, c| {
                    Joint::prismatic(joint_name.clone(), p, c, origin, axis, limits)
                })
            }
            "continuous" => {
                let velocity = limits(false)?.velocity;
                Box::new(move |p, c| {
                    Joint::continuous(joint_name.clone(), p, c, origin, axis, velocity)
                })
            }
            "fixed" => Box::new(move |p, c| Joint::fixed(joint_name.clone(), p, c, origin)),
            "floating" | "planar" => {
                return Err(UrdfError::UnsupportedJointType {
                    line,
                    joint: name,
                    kind: kind.to_string(),
                });
            }
            other => {
                return Err(UrdfError::UnknownJointType {
                    line,
                    joint: name,
                    kind: other.to_string(),
                });
            }
        };
        Ok(RawJoint {
            line,
            name,
            parent,
            child,
            build,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{JointKind, SplitMix64, iiwa14};
    use glam::DMat3;
    use std::f64::consts::FRAC_PI_2;

    const PANDA: &str = include_str!("../../../../assets/robots/panda/panda_arm.urdf");
    const IIWA: &str = include_str!("../../../../assets/robots/iiwa14/iiwa14.urdf");

    fn load(text: &str) -> (RobotModel, RobotGeometry) {
        match RobotModel::from_urdf(text) {
            Ok(loaded) => loaded,
            Err(error) => panic!("{error}"),
        }
    }

    fn error(text: &str) -> UrdfError {
        match parse(text) {
            Ok(_) => panic!("loaded a bad URDF"),
            Err(error) => error,
        }
    }

    /// Franka's published kinematics (modified Denavit–Hartenberg, Craig): per row `a` (m), `d`
    /// (m), `alpha` (rad); joint `i` is `RotX(alpha) · TransX(a) · RotZ(q_i) · TransZ(d)`, and the
    /// flange row has no joint.
    const PANDA_DH: [(f64, f64, f64); 8] = [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -FRAC_PI_2),
        (0.0, 0.316, FRAC_PI_2),
        (0.0825, 0.0, FRAC_PI_2),
        (-0.0825, 0.384, -FRAC_PI_2),
        (0.0, 0.0, FRAC_PI_2),
        (0.088, 0.0, FRAC_PI_2),
        (0.0, 0.107, 0.0),
    ];

    fn panda_dh_frames(q: &[f64]) -> Vec<DAffine3> {
        let mut frame = DAffine3::IDENTITY;
        let mut frames = vec![frame];
        for (i, &(a, d, alpha)) in PANDA_DH.iter().enumerate() {
            let theta = q.get(i).copied().unwrap_or(0.0);
            frame = frame
                * DAffine3::from_rotation_x(alpha)
                * DAffine3::from_translation(DVec3::new(a, 0.0, 0.0))
                * DAffine3::from_rotation_z(theta)
                * DAffine3::from_translation(DVec3::new(0.0, 0.0, d));
            frames.push(frame);
        }
        frames
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn panda_loads_with_its_joints_and_limits() {
        let (robot, geometry) = load(PANDA);
        assert_eq!(robot.name(), "panda");
        assert_eq!(robot.dof(), 7);
        assert_eq!(robot.links().len(), 9);
        assert_eq!(robot.root(), 0);
        let names: Vec<&str> = robot.joints().iter().map(|j| j.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "panda_joint1",
                "panda_joint2",
                "panda_joint3",
                "panda_joint4",
                "panda_joint5",
                "panda_joint6",
                "panda_joint7",
                "panda_joint8"
            ]
        );
        let limits: Vec<(f64, f64, f64)> = (0..7)
            .map(|v| {
                let l = robot.variable_limits(v).expect("limits");
                (l.lower, l.upper, l.velocity)
            })
            .collect();
        assert_eq!(limits[0], (-2.8973, 2.8973, 2.175));
        assert_eq!(limits[1], (-1.7628, 1.7628, 2.175));
        assert_eq!(limits[3], (-3.0718, -0.0698, 2.175));
        assert_eq!(limits[5], (-0.0175, 3.7525, 2.61));
        assert_eq!(limits[6], (-2.8973, 2.8973, 2.61));
        assert_eq!(robot.joints()[7].kind, JointKind::Fixed);
        assert!(
            robot.joints()[..7]
                .iter()
                .all(|j| j.kind == JointKind::Revolute)
        );
        // Home: zeros moved into the limits (joint 4 has no zero).
        assert_eq!(robot.home()[3], -0.0698);

        // Geometry: one cylinder envelope per link, for collision and drawing.
        assert_eq!(geometry.links.len(), 9);
        let link0 = &geometry.links[0];
        assert_eq!(link0.collision.len(), 1);
        assert_eq!(
            link0.collision[0].geometry(),
            &Geometry::Cylinder {
                radius: 0.11,
                length: 0.2
            }
        );
        assert!(
            (link0.collision[0].link_from_shape().translation - DVec3::new(-0.04, 0.0, 0.1))
                .length()
                < 1e-15
        );
        assert!(
            geometry
                .links
                .iter()
                .all(|l| l.collision.len() == 1 && l.visual.len() == 1)
        );
        assert!(matches!(
            geometry.links[5].visual[0].geometry,
            Geometry::Cylinder { radius, .. } if (radius - 0.08).abs() < 1e-12
        ));
        assert_eq!(
            geometry.ignored_pairs,
            (0..8).map(|l| (l, l + 1)).collect::<Vec<_>>()
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn panda_forward_kinematics_matches_published_parameters() {
        let (robot, _) = load(PANDA);
        // At q = 0 the flange is 0.088 m forward and 0.333 + 0.316 + 0.384 − 0.107 = 0.926 m up,
        // pointing down (x forward, y and z flipped).
        let zero = robot.forward_kinematics(&[0.0; 7]).expect("fk");
        assert!((zero[8].translation - DVec3::new(0.088, 0.0, 0.926)).length() < 1e-9);
        let down = DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0));
        assert!(zero[8].matrix3.abs_diff_eq(down, 1e-9));
        // Every link frame agrees with the DH chain at random configurations.
        let mut rng = SplitMix64::new(21);
        for _ in 0..50 {
            let q = robot.random_configuration(&mut rng);
            let frames = robot.forward_kinematics(&q).expect("fk");
            let expected = panda_dh_frames(&q);
            for (link, (frame, want)) in frames.iter().zip(&expected).enumerate() {
                assert!(frame.abs_diff_eq(*want, 1e-9), "link {link} at {q:?}");
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn iiwa_urdf_matches_the_built_in_model() {
        let (robot, geometry) = load(IIWA);
        let builtin = iiwa14::model();
        assert_eq!(robot.name(), builtin.name());
        assert_eq!(robot.links(), builtin.links());
        for (joint, want) in robot.joints().iter().zip(builtin.joints()) {
            assert_eq!((&joint.name, joint.kind), (&want.name, want.kind));
            assert_eq!((joint.parent, joint.child), (want.parent, want.child));
            assert_eq!(joint.axis, want.axis);
            assert!(
                joint
                    .parent_from_joint
                    .abs_diff_eq(want.parent_from_joint, 1e-15)
            );
            let (l, w) = (joint.limits, want.limits);
            assert!((l.lower - w.lower).abs() < 1e-15 && (l.upper - w.upper).abs() < 1e-15);
            assert!((l.velocity - w.velocity).abs() < 1e-15, "{}", joint.name);
        }
        let mut rng = SplitMix64::new(8);
        for _ in 0..100 {
            let q = builtin.random_configuration(&mut rng);
            let frames = robot.forward_kinematics(&q).expect("fk");
            let want = builtin.forward_kinematics(&q).expect("fk");
            for (frame, want) in frames.iter().zip(&want) {
                assert!(frame.abs_diff_eq(*want, 1e-12));
            }
        }
        // The same shapes as the built-in geometry.
        let builtin_geometry = iiwa14::geometry();
        for (link, (ours, want)) in geometry
            .links
            .iter()
            .zip(&builtin_geometry.links)
            .enumerate()
        {
            assert_eq!(ours.visual.len(), want.visual.len(), "link {link}");
            assert_eq!(ours.collision.len(), want.collision.len(), "link {link}");
            for (a, b) in ours.visual.iter().zip(&want.visual) {
                assert!(a.link_from_shape.abs_diff_eq(b.link_from_shape, 1e-15));
                assert_eq!(a.geometry, b.geometry);
                assert_eq!(a.color, b.color);
            }
            for (a, b) in ours.collision.iter().zip(&want.collision) {
                assert!(a.link_from_shape().abs_diff_eq(b.link_from_shape(), 1e-15));
                let (
                    Geometry::Cylinder { radius, length },
                    Geometry::Cylinder {
                        radius: r,
                        length: l,
                    },
                ) = (a.geometry(), b.geometry())
                else {
                    panic!("link {link}: not cylinders");
                };
                assert!((radius - r).abs() < 1e-12 && (length - l).abs() < 1e-12);
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn joint_kinds_defaults_and_shapes() {
        let text = r#"<?xml version="1.0"?>
<robot name="mixed" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <material name="blue"><color rgba="0 0 0.8 1"/></material>
  <link name="base">
    <visual><geometry><box size="0.1 0.2 0.3"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><capsule radius="0.05" length="0.2"/></geometry></collision>
  </link>
  <link name="slider">
    <visual>
      <geometry><mesh filename="package://m/slider.stl" scale="0.001 0.001 0.002"/></geometry>
      <material name="inline"><color rgba="1 0 0 1"/></material>
    </visual>
  </link>
  <link name="wheel"/>
  <link name="tool"/>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="slider"/>
    <origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/>
    <axis xyz="0 0 2"/>
    <limit lower="-0.1" upper="0.4" velocity="0.5" effort="10"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="slider"/><child link="wheel"/>
  </joint>
  <joint name="mount" type="fixed">
    <parent link="wheel"/><child link="tool"/>
    <origin xyz="0 0.1 0"/>
  </joint>
</robot>"#;
        let (robot, geometry) = load(text);
        assert_eq!(robot.dof(), 2);
        let slide = &robot.joints()[0];
        assert_eq!(slide.kind, JointKind::Prismatic);
        assert_eq!(slide.axis, DVec3::Z);
        assert_eq!(slide.limits, JointLimits::new(-0.1, 0.4, 0.5));
        let spin = &robot.joints()[1];
        assert_eq!(spin.kind, JointKind::Continuous);
        // No <axis>: the URDF default, x.
        assert_eq!(spin.axis, DVec3::X);
        assert_eq!(spin.limits.upper, f64::INFINITY);
        assert_eq!(spin.limits.velocity, 0.0);
        // The slider rises along z; the wheel spins about the slider's x (world y after the
        // quarter turn), which carries the tool (0.1 along y) up to z.
        let frames = robot.forward_kinematics(&[0.25, FRAC_PI_2]).expect("fk");
        assert!((frames[1].translation - DVec3::new(0.0, 0.0, 0.75)).length() < 1e-12);
        assert!((frames[3].translation - DVec3::new(0.0, 0.0, 0.85)).length() < 1e-12);
        // Shapes and colours.
        assert_eq!(
            geometry.links[0].visual[0].geometry,
            Geometry::Box {
                size: DVec3::new(0.1, 0.2, 0.3)
            }
        );
        assert_eq!(
            geometry.links[0].visual[0].color,
            Rgba([0.0, 0.0, 0.8, 1.0])
        );
        assert_eq!(
            geometry.links[0].collision[0].geometry(),
            &Geometry::Capsule {
                radius: 0.05,
                length: 0.2
            }
        );
        let slider = &geometry.links[1].visual[0];
        assert_eq!(slider.color, crate::mesh::FORBIDDEN_COLOR);
        assert_eq!(
            slider.geometry,
            Geometry::Mesh(MeshReference {
                filename: "package://m/slider.stl".into(),
                scale: DVec3::new(0.001, 0.001, 0.002)
            })
        );
        assert!(geometry.links[2].visual.is_empty());
        assert_eq!(geometry.ignored_pairs, vec![(0, 1), (1, 2), (2, 3)]);
        assert!(geometry.visual_mesh(0).is_some());
        assert!(geometry.visual_mesh(1).is_none());
    }

    /// A two-link robot whose joint is `joint` (after `<link name="a"/><link name="b"/>`).
    fn with_joint(joint: &str) -> String {
        format!("<robot name=\"r\">\n<link name=\"a\"/>\n<link name=\"b\"/>\n{joint}\n</robot>")
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn errors_name_the_line_and_the_problem() {
        let revolute = |body: &str| {
            with_joint(&format!(
                "<joint name=\"j\" type=\"revolute\">\n<parent link=\"a\"/><child link=\"b\"/>\n{body}\n</joint>"
            ))
        };
        let limit = "<limit lower=\"-1\" upper=\"1\" velocity=\"1\"/>";
        assert!(load(&revolute(limit)).0.dof() == 1);

        let e = error("<robot name=\"r\">\n<link name=\"a\">\n</robot>");
        assert!(matches!(e, UrdfError::Xml { line: 3, .. }), "{e}");
        let e = error("<sdf version=\"1.6\"/>");
        assert!(
            matches!(e, UrdfError::NotARobot { ref found, .. } if found == "sdf"),
            "{e}"
        );
        let e = error("<robot><link name=\"a\"/></robot>");
        assert!(
            matches!(
                e,
                UrdfError::MissingAttribute {
                    attribute: "name",
                    ..
                }
            ),
            "{e}"
        );
        let e = error("<robot name=\"r\"/>");
        assert!(matches!(e, UrdfError::NoLinks { .. }), "{e}");

        let e = error(&revolute(
            "<limit lower=\"-1\" upper=\"one\" velocity=\"1\"/>",
        ));
        assert!(
            matches!(e, UrdfError::BadNumber { line: 6, ref attribute, ref value, .. } if attribute == "upper" && value == "one"),
            "{e}"
        );
        assert!(
            e.to_string()
                .starts_with("line 6: <limit> attribute 'upper'"),
            "{e}"
        );
        let e = error(&revolute(&format!("<origin xyz=\"0 0\"/>{limit}")));
        assert!(matches!(e, UrdfError::BadNumber { .. }), "{e}");
        assert!(e.to_string().contains("3 finite numbers"), "{e}");
        let e = error(&revolute(""));
        assert!(
            matches!(
                e,
                UrdfError::MissingElement {
                    child: "limit",
                    line: 4,
                    ..
                }
            ),
            "{e}"
        );
        let e = error(&revolute("<limit lower=\"-1\" upper=\"1\"/>"));
        assert!(
            matches!(
                e,
                UrdfError::MissingAttribute {
                    attribute: "velocity",
                    ..
                }
            ),
            "{e}"
        );
        let e = error(&revolute(
            "<limit lower=\"1\" upper=\"-1\" velocity=\"1\"/>",
        ));
        assert!(matches!(e, UrdfError::InvalidValue { .. }), "{e}");
        let e = error(&revolute(&format!("<axis xyz=\"0 0 0\"/>{limit}")));
        assert!(e.to_string().contains("zero vector"), "{e}");

        let e = error(&with_joint(
            "<joint name=\"j\" type=\"screw\"><parent link=\"a\"/><child link=\"b\"/></joint>",
        ));
        assert!(
            matches!(e, UrdfError::UnknownJointType { line: 4, ref kind, .. } if kind == "screw"),
            "{e}"
        );
        let e = error(&with_joint(
            "<joint name=\"j\" type=\"floating\"><parent link=\"a\"/><child link=\"b\"/></joint>",
        ));
        assert!(matches!(e, UrdfError::UnsupportedJointType { .. }), "{e}");
        let e = error(&with_joint(
            "<joint name=\"j\" type=\"fixed\"><parent link=\"base\"/><child link=\"b\"/></joint>",
        ));
        assert!(
            matches!(e, UrdfError::UnknownLink { role: "parent", ref link, line: 4, .. } if link == "base"),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "line 4: joint 'j' names parent link 'base', which is not defined"
        );
        let e = error(&with_joint(
            "<joint name=\"j\" type=\"fixed\"><child link=\"b\"/></joint>",
        ));
        assert!(
            matches!(
                e,
                UrdfError::MissingElement {
                    child: "parent",
                    ..
                }
            ),
            "{e}"
        );
        let e = error(&with_joint(""));
        assert!(
            matches!(e, UrdfError::SeveralRoots { ref roots } if roots.len() == 2),
            "{e}"
        );

        let cycle = "<robot name=\"r\">\n<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\n\
            <joint name=\"ab\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n\
            <joint name=\"bc\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint>\n\
            <joint name=\"ca\" type=\"fixed\"><parent link=\"c\"/><child link=\"a\"/></joint>\n</robot>";
        let e = error(cycle);
        assert!(
            matches!(e, UrdfError::Cycle { ref joints, line: 3 } if joints.len() == 3),
            "{e}"
        );
        assert!(e.to_string().contains("ab -> bc -> ca"), "{e}");
        let two_parents = "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\
            <joint name=\"ab\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\
            <joint name=\"cb\" type=\"fixed\"><parent link=\"c\"/><child link=\"b\"/></joint></robot>";
        assert!(matches!(error(two_parents), UrdfError::SecondParent { .. }));
        let e = error("<robot name=\"r\">\n<link name=\"a\"/>\n<link name=\"a\"/>\n</robot>");
        assert!(
            matches!(
                e,
                UrdfError::DuplicateLink {
                    line: 3,
                    first_line: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = error(&with_joint(
            "<joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n\
             <joint name=\"j\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint>",
        ));
        assert!(matches!(e, UrdfError::DuplicateJoint { .. }), "{e}");

        let shape = |geometry: &str| {
            format!(
                "<robot name=\"r\">\n<link name=\"a\">\n<collision>\n<geometry>{geometry}</geometry>\n</collision>\n</link>\n</robot>"
            )
        };
        let e = error(&shape("<cone radius=\"1\" length=\"1\"/>"));
        assert!(
            matches!(e, UrdfError::UnknownGeometry { line: 4, found: Some(ref tag) } if tag == "cone"),
            "{e}"
        );
        let e = error(&shape("<sphere radius=\"-0.1\"/>"));
        assert!(matches!(e, UrdfError::InvalidValue { line: 4, .. }), "{e}");
        let e = error(&shape("<cylinder radius=\"0.1\"/>"));
        assert!(
            matches!(
                e,
                UrdfError::MissingAttribute {
                    attribute: "length",
                    ..
                }
            ),
            "{e}"
        );
        let e = error(&shape("<mesh/>"));
        assert!(
            matches!(
                e,
                UrdfError::MissingAttribute {
                    attribute: "filename",
                    ..
                }
            ),
            "{e}"
        );
        let e = error("<robot name=\"r\"><link name=\"a\"><visual/></link></robot>");
        assert!(
            matches!(
                e,
                UrdfError::MissingElement {
                    child: "geometry",
                    ..
                }
            ),
            "{e}"
        );
    }
}
