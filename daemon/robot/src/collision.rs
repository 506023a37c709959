//! Collision distances of both arms — self, inter-arm and arm–object — with parry3d-f64
//! (f64 throughout: f32 GJK over-estimates capsule distances by up to 11 mm,
//! docs/dependency-facts.md).
//!
//! Links are capsules from the URDF's `<collision><capsule>`; a `<collision><box>` or
//! `<cylinder>` is a shape fixed to its link (the mount an arm stands on), part of the robot
//! like a link; objects are the priors' boxes. A capsule named [`FINGERS`] (the gripper's
//! fingers over their travel) counts for self and inter-arm collision only: the fingers are
//! the part meant to touch what is grasped and the surface it rests on. An object a hand
//! holds (`ObjectPrior::held_by`) is not counted against the links next to that hand (the
//! links [`MIN_CHAIN_SEPARATION`] keeps apart from it), and [`CollisionModel::carry`] fixes it
//! in the hand's frame, so the configurations a plan passes through carry it along.
//! Capsule pairs use the exact segment–segment distance minus the radii (negative: depth of
//! penetration); capsule–box pairs the closed-form segment–box distance
//! ([`segment_box`](crate::segment_box)) minus the radius, and where the capsule's axis meets
//! the box GJK with a persistent simplex and EPA (persistent too) for the penetration depth;
//! capsule–cylinder pairs GJK and EPA. Pairs whose bounding spheres are further apart than
//! [`CollisionModel::set_exact_within_m`] get that lower bound instead. A sequence of queries
//! whose configurations lie close together (a path, a chunk's steps) can
//! cull the pairs of the last full query that lay out of its reach
//! ([`CollisionModel::keep_pairs_within`]): the safety filter does, with its motion bound.
//! Everything is sized at start-up: [`CollisionModel::clearance`] allocates nothing.
//!
//! ```
//! use dgv_robot::{collision::CollisionModel, kinematics::Kinematics};
//! let robot = urdf_rs::read_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/robots/dual_panda.urdf")).unwrap();
//! let fk = Kinematics::from_urdf(&robot).unwrap();
//! let mut model = CollisionModel::from_urdf(&robot, &fk, 64).unwrap();
//! let mut frames = fk.frame_buffer();
//! let home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
//! let q: [f64; 14] = core::array::from_fn(|i| home[i % 7]);
//! fk.compute(&q, &mut frames);
//! let clearance = model.clearance(&frames, &[]);
//! assert!(clearance.self_m > 0.0 && clearance.inter_arm_m > 0.3);
//! ```

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rot3, Vector};
use parry3d_f64::query::closest_points::closest_points_segment_segment_with_locations_nD;
use parry3d_f64::query::details::distance_segment_segment;
use parry3d_f64::query::epa::EPA;
use parry3d_f64::query::gjk::{self, CsoPoint, GJKResult, VoronoiSimplex};
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Segment, SupportMap};

use dgv_ipc::limits::JOINT_COUNT;

use crate::kinematics::Kinematics;
use crate::robot_description::RobotModelError;
use crate::segment_box::segment_box_distance_squared;

/// Links this close or closer along a chain are never checked against each other: their
/// capsules overlap at the shared joint by construction. Counted over the links that have
/// collision geometry, so the hand (behind the flange frame) is two links from link 6.
pub const MIN_CHAIN_SEPARATION: usize = 3;

/// Name of a `<collision>` capsule that is checked against the arms and their mounts but not
/// against objects (the gripper's fingers).
pub const FINGERS: &str = "fingers";

/// A link capsule, in its link frame.
#[derive(Debug, Clone)]
struct LinkCapsule {
    frame: usize,
    arm: usize,
    chain_position: usize,
    a: Point3<f64>,
    b: Point3<f64>,
    radius: f64,
    /// The hand and the links just before it, which may touch a grasped target.
    near_hand: bool,
    /// Checked against objects (all but the [`FINGERS`]).
    objects: bool,
}

/// The geometry of a [`FixedShape`].
#[derive(Debug, Clone, Copy)]
enum FixedGeometry {
    Cuboid(Cuboid),
    /// parry's cylinders lie along their local y axis (the pose turns URDF's z onto it).
    Cylinder(Cylinder),
}

impl FixedGeometry {
    /// Radius of the sphere about the shape's centre that contains it (m).
    fn bounding_radius_m(&self) -> f64 {
        match self {
            Self::Cuboid(c) => c.half_extents.length(),
            Self::Cylinder(c) => c.radius.hypot(c.half_height),
        }
    }
}

/// A box or cylinder fixed in a link's frame (the mount an arm stands on): checked against
/// that arm's links like a self-collision pair, and against the other arm's like an
/// inter-arm pair.
#[derive(Debug, Clone)]
struct FixedShape {
    frame: usize,
    chain_position: usize,
    /// Shape centre pose in the link frame.
    pose: Isometry3<f64>,
    geometry: FixedGeometry,
    /// The URDF `<collision name>`, if any.
    name: Option<String>,
}

/// A collision part's shape in its link frame ([`CollisionModel::part_shape`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PartShape {
    /// A capsule: the axis from `a` to `b`, and the radius.
    Capsule {
        /// One end of the axis.
        a: Point3<f64>,
        /// The other end.
        b: Point3<f64>,
        /// Radius (m).
        radius_m: f64,
    },
    /// A box centred at `pose`.
    Box {
        /// Centre and axes in the link frame.
        pose: Isometry3<f64>,
        /// Half extents along its axes (m).
        half_extents_m: Vector3<f64>,
    },
    /// A cylinder centred at `pose`, its axis along the pose's local y.
    Cylinder {
        /// Centre and axes in the link frame.
        pose: Isometry3<f64>,
        /// Radius (m).
        radius_m: f64,
        /// Half the length along the axis (m).
        half_height_m: f64,
    },
}

/// An object box in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectBox {
    /// Pose of the box centre.
    pub pose: Isometry3<f64>,
    /// Half extents along the box axes (m).
    pub half_extents: Vector3<f64>,
    /// A task target: the hand may touch it (grasping), the rest of the arm may not.
    pub target: bool,
    /// The arm whose hand holds the object rigidly, if any.
    pub held_by: Option<usize>,
    /// Where a held object sits in its hand's frame, once [`CollisionModel::carry`] has seen
    /// it: each query then places it by the hand's pose instead of `pose`.
    pub carried: Option<Carried>,
}

/// A held object's pose in its hand's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carried {
    /// FK frame of the hand.
    pub frame: usize,
    /// The box centre's pose in that frame.
    pub in_hand: Isometry3<f64>,
}

impl ObjectBox {
    /// The box of a prior: pose `[x y z qx qy qz qw]`, box `[min xyz, max xyz]` in the
    /// object frame.
    pub fn from_prior(prior: &dgv_ipc::ObjectPrior) -> Self {
        let p = &prior.pose;
        let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(p[6], p[3], p[4], p[5]));
        let b = &prior.box_m;
        let centre_local = Vector3::new(b[0] + b[3], b[1] + b[4], b[2] + b[5]) * 0.5;
        let half_extents = Vector3::new(b[3] - b[0], b[4] - b[1], b[5] - b[2]) * 0.5;
        let origin = Isometry3::from_parts(Vector3::new(p[0], p[1], p[2]).into(), rotation);
        Self {
            pose: origin * Isometry3::translation(centre_local.x, centre_local.y, centre_local.z),
            half_extents,
            target: prior.target == 1,
            held_by: (prior.held_by as usize).checked_sub(1),
            carried: None,
        }
    }
}

/// Signed distance between two capsules given by segment end points and radii (m; negative:
/// penetration depth, exact).
pub fn capsule_capsule_m(
    a: (Point3<f64>, Point3<f64>),
    radius_a: f64,
    b: (Point3<f64>, Point3<f64>),
    radius_b: f64,
) -> f64 {
    let sa = Segment::new(to_parry(&a.0), to_parry(&a.1));
    let sb = Segment::new(to_parry(&b.0), to_parry(&b.1));
    distance_segment_segment(&Pose::IDENTITY, &sa, &sb) - radius_a - radius_b
}

/// Capsule–box signed distance with a persistent GJK simplex and EPA (no allocation per
/// query once warmed up).
pub struct CapsuleBoxQuery {
    simplex: VoronoiSimplex,
    epa: EPA,
}

impl Default for CapsuleBoxQuery {
    fn default() -> Self {
        Self::new()
    }
}

impl CapsuleBoxQuery {
    /// A query object, warmed up so EPA's buffers reach their working size now.
    pub fn new() -> Self {
        let mut query = Self {
            simplex: VoronoiSimplex::new(),
            epa: EPA::new(),
        };
        // EPA's buffers grow with the number of polytope faces a query needs (≤ 100
        // iterations). Deep, oblique penetrations of thin boxes by fat capsules need the
        // most; run a spread of them so the buffers reach their working size at start-up.
        for k in 0..2000 {
            let t = k as f64;
            let object = ObjectBox {
                pose: Isometry3::from_parts(
                    Vector3::new(
                        0.03 * (t * 0.7).sin(),
                        0.03 * (t * 1.3).cos(),
                        0.02 * (t * 0.3).sin(),
                    )
                    .into(),
                    UnitQuaternion::from_euler_angles(t * 0.37, t * 0.21, t * 0.53),
                ),
                half_extents: Vector3::new(
                    0.01 + 0.2 * (t * 0.11).sin().abs(),
                    0.01 + 0.2 * (t * 0.17).cos().abs(),
                    0.01 + 0.2 * (t * 0.05).sin().abs(),
                ),
                target: false,
                held_by: None,
                carried: None,
            };
            let radius = 0.02 + 0.1 * (t * 0.29).sin().abs();
            let half = 0.3 * (t * 0.07).cos().abs();
            let _ = query.signed_distance_m(
                (Point3::new(-half, 0.0, 0.0), Point3::new(half, 0.0, 0.0)),
                radius,
                &object,
            );
        }
        // Round shapes never let EPA converge early: overlapping balls run it to its
        // iteration limit, which bounds the buffer sizes any capsule–box query can need.
        for k in 0..64 {
            let t = k as f64;
            let pos12 = Pose::from_translation(Vector::new(0.01 * t.sin(), 0.01 * t.cos(), 0.001 * t));
            let (a, b) = (Ball::new(0.1 + 0.01 * t), Ball::new(0.2));
            query
                .simplex
                .reset(CsoPoint::from_shapes(&pos12, &a, &b, Vector::X));
            if let GJKResult::Intersection =
                gjk::closest_points(&pos12, &a, &b, f64::MAX, true, &mut query.simplex)
            {
                let _ = query.epa.closest_points(&pos12, &a, &b, &query.simplex);
            }
        }
        query
    }

    /// Signed distance between a capsule (world end points, radius) and a box (m; negative:
    /// penetration depth from EPA).
    pub fn signed_distance_m(
        &mut self,
        segment: (Point3<f64>, Point3<f64>),
        radius: f64,
        object: &ObjectBox,
    ) -> f64 {
        let capsule = Capsule::new(to_parry(&segment.0), to_parry(&segment.1), radius);
        let he = object.half_extents;
        self.capsule_convex(
            &capsule,
            &pose_to_parry(&object.pose),
            &Cuboid::new(Vector::new(he.x, he.y, he.z)),
            true,
        )
    }

    /// The signed distance to a cylinder at `pose` (axis along its local y) from a capsule whose
    /// bounding sphere is `sphere`: exact when neither lower bound exceeds `exact_within_m`,
    /// else that lower bound: the gap between the bounding spheres, then the distance to the
    /// capsule around the cylinder (its axis, its radius), a segment–segment distance.
    fn bounded_cylinder_distance_m(
        &mut self,
        capsule: &Capsule,
        sphere: (Vector, f64),
        pose: &Pose,
        cylinder: &Cylinder,
        exact_within_m: f64,
    ) -> f64 {
        let bounding_radius_m = cylinder.radius.hypot(cylinder.half_height);
        let lower_bound = sphere_gap_m(sphere, (pose.translation, bounding_radius_m));
        if lower_bound > exact_within_m {
            return lower_bound;
        }
        let h = cylinder.half_height;
        let axis = Segment::new(
            pose.transform_point(Vector::new(0.0, -h, 0.0)),
            pose.transform_point(Vector::new(0.0, h, 0.0)),
        );
        let around = distance_segment_segment(&Pose::IDENTITY, &capsule.segment, &axis)
            - capsule.radius
            - cylinder.radius;
        if around > exact_within_m {
            return around;
        }
        self.capsule_convex(capsule, pose, cylinder, true)
    }

    /// The signed distance to a box at `pose`, exact when the bounding spheres are within
    /// `exact_within_m` of each other (else their gap, a lower bound): in closed form
    /// ([`segment_box`](crate::segment_box)) unless the capsule's axis meets the box, where
    /// GJK and EPA measure the depth (`depth`; else 0 there).
    fn bounded_box_distance_m(
        &mut self,
        capsule: &Capsule,
        sphere: (Vector, f64),
        pose: &Pose,
        cuboid: &Cuboid,
        exact_within_m: f64,
        depth: bool,
    ) -> f64 {
        let lower_bound = sphere_gap_m(sphere, (pose.translation, cuboid.half_extents.length()));
        if lower_bound > exact_within_m {
            return lower_bound;
        }
        let s = &capsule.segment;
        let d2 = segment_box_distance_squared(
            pose.inverse_transform_point(s.a),
            pose.inverse_transform_point(s.b),
            cuboid.half_extents,
        );
        if d2 > 0.0 {
            d2.sqrt() - capsule.radius
        } else {
            self.capsule_convex(capsule, pose, cuboid, depth)
        }
    }

    /// GJK between a capsule (world) and a convex shape at `pose`, its simplex started from
    /// the direction between them; the simplex is left for EPA.
    fn gjk<S: SupportMap>(&mut self, capsule: &Capsule, pose: &Pose, shape: &S) -> GJKResult {
        let dir = -pose.translation;
        let dir = if dir.length_squared() > 1e-18 {
            dir.normalize()
        } else {
            Vector::X
        };
        self.simplex
            .reset(CsoPoint::from_shapes(pose, capsule, shape, dir));
        gjk::closest_points(pose, capsule, shape, f64::MAX, true, &mut self.simplex)
    }

    /// The closest points of a capsule (world) and a convex shape at `pose`, and the unit
    /// vector that moving the capsule along grows their signed distance: from the shape's
    /// point to the capsule's when apart, back along EPA's penetration when they meet.
    /// `None` where GJK or EPA find no direction (touching exactly).
    fn witness<S: SupportMap>(
        &mut self,
        capsule: &Capsule,
        pose: &Pose,
        shape: &S,
    ) -> Option<(Vector, Vector, Vector)> {
        let (p1, p2, towards) = match self.gjk(capsule, pose, shape) {
            GJKResult::ClosestPoints(p1, p2, _) => (p1, p2, p1 - p2),
            GJKResult::Intersection => {
                let (p1, p2, _) = self.epa.closest_points(pose, capsule, shape, &self.simplex)?;
                (p1, p2, p2 - p1)
            }
            GJKResult::NoIntersection(_) | GJKResult::Proximity(_) => return None,
        };
        let length = towards.length();
        (length > 1e-12).then(|| (p1, p2, towards / length))
    }

    /// Signed distance (`depth`: EPA's penetration depth where they meet, else 0 there).
    fn capsule_convex<S: SupportMap>(
        &mut self,
        capsule: &Capsule,
        pose: &Pose,
        shape: &S,
        depth: bool,
    ) -> f64 {
        match self.gjk(capsule, pose, shape) {
            GJKResult::ClosestPoints(p1, p2, _) => (p1 - p2).length(),
            GJKResult::Intersection if !depth => 0.0,
            GJKResult::Intersection => match self.epa.closest_points(pose, capsule, shape, &self.simplex) {
                Some((p1, p2, _)) => -(p1 - p2).length(),
                None => 0.0,
            },
            GJKResult::NoIntersection(_) | GJKResult::Proximity(_) => 0.0,
        }
    }
}

/// Smallest distances found by one query, with the pair that has it. Negative distances are
/// penetration depths. `f64::INFINITY` when a class has no pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Between links of the same arm (m).
    pub self_m: f64,
    /// Parts of the closest self pair (see [`CollisionModel::part_frame`]).
    pub self_pair: (usize, usize),
    /// Between the two arms (m).
    pub inter_arm_m: f64,
    /// Parts of the closest inter-arm pair.
    pub inter_arm_pair: (usize, usize),
    /// Between an arm and an object (m).
    pub object_m: f64,
    /// Capsule and object index of the closest arm–object pair.
    pub object_pair: (usize, usize),
}

/// The class a pair of a [`Clearance`] comes from, for [`CollisionModel::witness`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairClass {
    /// A self or inter-arm pair: two capsules, or a capsule and a shape fixed to a link
    /// (`Clearance::self_pair`, `Clearance::inter_arm_pair`).
    Robot,
    /// A capsule and an object (`Clearance::object_pair`).
    Object,
}

/// Where one pair is closest, and the direction its signed distance grows in: what the
/// clearance gradient is taken from ([`CollisionModel::witness`],
/// [`Witness::distance_gradient`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Witness {
    /// The closest point of the pair's first part (a link capsule), world frame.
    pub point_a: Point3<f64>,
    /// The FK frame that part is fixed to.
    pub frame_a: usize,
    /// The closest point of the second part, world frame.
    pub point_b: Point3<f64>,
    /// The FK frame the second part is fixed to (a link, a carrying hand); `None` for an
    /// object standing in the world.
    pub frame_b: Option<usize>,
    /// Unit vector, world frame: moving the first part along it grows the signed distance.
    pub normal: Vector3<f64>,
}

impl Witness {
    /// The gradient of the pair's signed distance over the 14 joints (m/rad) at the
    /// configuration whose FK frames are `frames` (those the witness was taken at):
    /// `normal · (v_a − v_b)`, each point's rates from [`Kinematics::add_point_gradient`].
    pub fn distance_gradient(&self, fk: &Kinematics, frames: &[Isometry3<f64>]) -> [f64; JOINT_COUNT] {
        let mut gradient = [0.0; JOINT_COUNT];
        fk.add_point_gradient(
            frames,
            self.frame_a,
            &self.point_a,
            &self.normal,
            1.0,
            &mut gradient,
        );
        if let Some(frame_b) = self.frame_b {
            fk.add_point_gradient(frames, frame_b, &self.point_b, &self.normal, -1.0, &mut gradient);
        }
        gradient
    }
}

/// Link capsules, the pairs to check, and the query scratch.
pub struct CollisionModel {
    capsules: Vec<LinkCapsule>,
    self_pairs: Vec<(usize, usize)>,
    inter_arm_pairs: Vec<(usize, usize)>,
    fixed_shapes: Vec<FixedShape>,
    /// (capsule, fixed shape) pairs counted as self collision, then as inter-arm collision.
    self_fixed_pairs: Vec<(usize, usize)>,
    inter_arm_fixed_pairs: Vec<(usize, usize)>,
    /// World poses of the fixed shapes in the last query.
    fixed_shape_world: Vec<Pose>,
    world: Vec<Capsule>,
    /// Bounding sphere (centre, radius) of each world capsule in the last query.
    world_spheres: Vec<(Vector, f64)>,
    /// Capsule × object signed distances of the last query that filled the table (row-major
    /// by capsule).
    link_object_m: Vec<f64>,
    max_objects: usize,
    /// Per arm: the frame and chain position of its hand capsule (`*_hand`), if it has one.
    hands: Vec<Option<(usize, usize)>>,
    exact_within_m: f64,
    /// Whether [`clearance`](CollisionModel::clearance) fills `link_object_m` (the pairs that
    /// count for no class, a target near its hand, are skipped when not).
    object_table: bool,
    /// Queries answered so far ([`clearance`](CollisionModel::clearance) and
    /// [`object_distances`](CollisionModel::object_distances)).
    queries: u64,
    boxes: CapsuleBoxQuery,
    /// Each pair's distance in the last full query of every class ([`PairIndex`] order), or
    /// infinity for a pair that counted for no class there.
    pair_distance_m: Vec<f64>,
    /// Whether `pair_distance_m` is that of the last query.
    pair_distances_current: bool,
    /// The pairs [`keep_pairs_within`](CollisionModel::keep_pairs_within) kept.
    kept: KeptPairs,
    /// Whether the queries compute only `kept`.
    culling: bool,
    /// World pose and shape of each object in the current query.
    object_world: Vec<(Pose, Cuboid)>,
}

/// Where a pair's distance sits in [`CollisionModel::pair_distance_m`]: self pairs, inter-arm
/// pairs, self pairs with fixed shapes, inter-arm pairs with fixed shapes, then capsule ×
/// object (row-major by capsule).
#[derive(Debug, Clone, Copy)]
struct PairIndex {
    inter_arm: usize,
    self_fixed: usize,
    inter_arm_fixed: usize,
    object: usize,
    end: usize,
}

impl PairIndex {
    fn of(model_sizes: (usize, usize, usize, usize), capsules: usize, max_objects: usize) -> Self {
        let (s, i, sf, isf) = model_sizes;
        Self {
            inter_arm: s,
            self_fixed: s + i,
            inter_arm_fixed: s + i + sf,
            object: s + i + sf + isf,
            end: s + i + sf + isf + capsules * max_objects,
        }
    }
}

/// The pairs a sequence of queries still computes (see [`CollisionModel::keep_pairs_within`]),
/// each list with room for every pair of its kind.
#[derive(Debug, Clone, Default)]
struct KeptPairs {
    self_pairs: Vec<(usize, usize)>,
    inter_arm_pairs: Vec<(usize, usize)>,
    self_fixed_pairs: Vec<(usize, usize)>,
    inter_arm_fixed_pairs: Vec<(usize, usize)>,
    /// (capsule, object).
    object_pairs: Vec<(usize, usize)>,
}

/// The gap between two bounding spheres `(centre, radius)`: a lower bound of the distance
/// between anything inside them (m; negative when they overlap).
fn sphere_gap_m(a: (Vector, f64), b: (Vector, f64)) -> f64 {
    (a.0 - b.0).length() - a.1 - b.1
}

/// Default for [`CollisionModel::set_exact_within_m`] (m).
pub const DEFAULT_EXACT_WITHIN_M: f64 = 0.5;

fn to_parry(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

fn pose_to_parry(pose: &Isometry3<f64>) -> Pose {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    Pose::from_parts(Vector::new(t.x, t.y, t.z), Rot3::from_xyzw(q.i, q.j, q.k, q.w))
}

impl CollisionModel {
    /// Reads every link capsule on the FK chains; `max_objects` sizes the arm–object table.
    pub fn from_urdf(
        robot: &urdf_rs::Robot,
        fk: &Kinematics,
        max_objects: usize,
    ) -> Result<Self, RobotModelError> {
        let mut capsules = Vec::new();
        let mut fixed_shapes = Vec::new();
        let mut geometric_links = std::collections::BTreeMap::<usize, usize>::new();
        for (frame, name) in fk.frame_names().iter().enumerate() {
            let link = robot.links.iter().find(|l| &l.name == name).ok_or_else(|| {
                RobotModelError::MissingJoint {
                    joint: format!("(link `{name}`)"),
                }
            })?;
            let arm = fk.arm_of_frame(frame);
            // Position among the arm's links that have collision geometry: frames without any
            // (flange, grasp) do not separate two links.
            let links_before = geometric_links.entry(arm).or_insert(0);
            let chain_position = *links_before;
            if !link.collision.is_empty() {
                *links_before += 1;
            }
            for collision in &link.collision {
                let [x, y, z] = collision.origin.xyz.0;
                let [r, p, yaw] = collision.origin.rpy.0;
                let origin = Isometry3::from_parts(
                    Vector3::new(x, y, z).into(),
                    UnitQuaternion::from_euler_angles(r, p, yaw),
                );
                let (radius, length) = match collision.geometry {
                    urdf_rs::Geometry::Capsule { radius, length } => (radius, length),
                    urdf_rs::Geometry::Box { ref size } => {
                        let [sx, sy, sz] = size.0;
                        if !(sx > 0.0 && sy > 0.0 && sz > 0.0) {
                            return Err(RobotModelError::BadLimit {
                                joint: name.clone(),
                                limit: "collision",
                                problem: format!("box size {sx} {sy} {sz} must be positive"),
                            });
                        }
                        fixed_shapes.push(FixedShape {
                            frame,
                            chain_position,
                            pose: origin,
                            name: collision.name.clone(),
                            geometry: FixedGeometry::Cuboid(Cuboid::new(Vector::new(sx, sy, sz) * 0.5)),
                        });
                        continue;
                    }
                    urdf_rs::Geometry::Cylinder { radius, length } => {
                        if !(radius > 0.0 && length > 0.0) {
                            return Err(RobotModelError::BadLimit {
                                joint: name.clone(),
                                limit: "collision",
                                problem: format!("cylinder radius {radius} / length {length} must be positive"),
                            });
                        }
                        // URDF's cylinder axis is z, parry's y.
                        let y_to_z = UnitQuaternion::from_euler_angles(core::f64::consts::FRAC_PI_2, 0.0, 0.0);
                        fixed_shapes.push(FixedShape {
                            frame,
                            chain_position,
                            pose: origin * Isometry3::from_parts(Vector3::zeros().into(), y_to_z),
                            name: collision.name.clone(),
                            geometry: FixedGeometry::Cylinder(Cylinder::new(length / 2.0, radius)),
                        });
                        continue;
                    }
                    _ => {
                        return Err(RobotModelError::BadLimit {
                            joint: name.clone(),
                            limit: "collision",
                            problem: "must be a <capsule radius length>, a <box size> or a <cylinder radius length> (boxes and cylinders stay fixed to their link)"
                                .into(),
                        })
                    }
                };
                if !(radius > 0.0 && length >= 0.0) {
                    return Err(RobotModelError::BadLimit {
                        joint: name.clone(),
                        limit: "collision",
                        problem: format!("capsule radius {radius} / length {length} must be positive"),
                    });
                }
                let half = length / 2.0;
                capsules.push(LinkCapsule {
                    frame,
                    arm,
                    chain_position,
                    a: origin * Point3::new(0.0, 0.0, -half),
                    b: origin * Point3::new(0.0, 0.0, half),
                    radius,
                    near_hand: name.ends_with("_hand") || name.ends_with("_link7"),
                    objects: collision.name.as_deref() != Some(FINGERS),
                });
            }
        }
        let mut self_pairs = Vec::new();
        let mut inter_arm_pairs = Vec::new();
        for i in 0..capsules.len() {
            for j in i + 1..capsules.len() {
                let (a, b) = (&capsules[i], &capsules[j]);
                if a.arm != b.arm {
                    inter_arm_pairs.push((i, j));
                } else if a.chain_position.abs_diff(b.chain_position) >= MIN_CHAIN_SEPARATION {
                    self_pairs.push((i, j));
                }
            }
        }
        let mut self_fixed_pairs = Vec::new();
        let mut inter_arm_fixed_pairs = Vec::new();
        for (b, fixed) in fixed_shapes.iter().enumerate() {
            let box_arm = fk.arm_of_frame(fixed.frame);
            for (c, capsule) in capsules.iter().enumerate() {
                if capsule.arm != box_arm {
                    inter_arm_fixed_pairs.push((c, b));
                } else if capsule.chain_position.abs_diff(fixed.chain_position) >= MIN_CHAIN_SEPARATION {
                    self_fixed_pairs.push((c, b));
                }
            }
        }
        let world: Vec<Capsule> = capsules
            .iter()
            .map(|c| Capsule::new(to_parry(&c.a), to_parry(&c.b), c.radius))
            .collect();
        let hands = (0..dgv_ipc::limits::ARM_COUNT)
            .map(|arm| {
                fk.frame_names().iter().enumerate().find_map(|(frame, name)| {
                    let hand = name.ends_with("_hand") && fk.arm_of_frame(frame) == arm;
                    let capsule = capsules.iter().find(|c| c.frame == frame && hand)?;
                    Some((frame, capsule.chain_position))
                })
            })
            .collect();
        let index = PairIndex::of(
            (
                self_pairs.len(),
                inter_arm_pairs.len(),
                self_fixed_pairs.len(),
                inter_arm_fixed_pairs.len(),
            ),
            capsules.len(),
            max_objects,
        );
        let kept = KeptPairs {
            self_pairs: Vec::with_capacity(self_pairs.len()),
            inter_arm_pairs: Vec::with_capacity(inter_arm_pairs.len()),
            self_fixed_pairs: Vec::with_capacity(self_fixed_pairs.len()),
            inter_arm_fixed_pairs: Vec::with_capacity(inter_arm_fixed_pairs.len()),
            object_pairs: Vec::with_capacity(capsules.len() * max_objects),
        };
        Ok(Self {
            pair_distance_m: vec![f64::INFINITY; index.end],
            pair_distances_current: false,
            kept,
            culling: false,
            object_world: vec![(Pose::IDENTITY, Cuboid::new(Vector::ZERO)); max_objects],
            link_object_m: vec![f64::INFINITY; capsules.len() * max_objects],
            capsules,
            self_pairs,
            inter_arm_pairs,
            fixed_shape_world: vec![Pose::IDENTITY; fixed_shapes.len()],
            fixed_shapes,
            self_fixed_pairs,
            inter_arm_fixed_pairs,
            world_spheres: vec![(Vector::ZERO, 0.0); world.len()],
            world,
            max_objects,
            hands,
            exact_within_m: DEFAULT_EXACT_WITHIN_M,
            object_table: true,
            queries: 0,
            boxes: CapsuleBoxQuery::new(),
        })
    }

    /// Pairs whose bounding spheres are further apart than this get that bound instead of an
    /// exact distance (a lower bound, so nothing closer is ever missed): every class's
    /// smallest distance is exact whenever it is below this. Set it to at least the largest
    /// distance anyone reads exactly: the collision margins and the graph's operating
    /// distance.
    pub fn set_exact_within_m(&mut self, distance_m: f64) {
        self.exact_within_m = distance_m;
    }

    /// Whether [`clearance`](Self::clearance) fills the capsule × object table
    /// ([`link_object_m`](Self::link_object_m); on by default). Off, the pairs that count
    /// for no class (a task target next to a hand) are not computed at all.
    pub fn keep_object_table(&mut self, keep: bool) {
        self.object_table = keep;
    }

    /// Queries answered since start-up (the pipeline bounds them per cycle).
    pub fn queries(&self) -> u64 {
        self.queries
    }

    /// The distance within which arm–object pairs are computed exactly (m).
    pub fn exact_within_m(&self) -> f64 {
        self.exact_within_m
    }

    /// Number of link capsules.
    pub fn capsule_count(&self) -> usize {
        self.capsules.len()
    }

    /// FK frame index of capsule `capsule`.
    pub fn capsule_frame(&self, capsule: usize) -> usize {
        self.capsules[capsule].frame
    }

    /// Number of parts a [`Clearance`] self or inter-arm pair names: the capsules, then the
    /// fixed boxes and cylinders (index `capsule_count() + k` is fixed shape `k`).
    pub fn part_count(&self) -> usize {
        self.capsules.len() + self.fixed_shapes.len()
    }

    /// FK frame index of part `part` (a capsule or, from `capsule_count()` on, a fixed shape).
    pub fn part_frame(&self, part: usize) -> usize {
        match part.checked_sub(self.capsules.len()) {
            Some(b) => self.fixed_shapes[b].frame,
            None => self.capsules[part].frame,
        }
    }

    /// The shape of part `part` in its link frame (for drawing the robot): a capsule's axis end
    /// points and radius, or a fixed shape's pose and geometry.
    pub fn part_shape(&self, part: usize) -> PartShape {
        match part.checked_sub(self.capsules.len()) {
            None => {
                let c = &self.capsules[part];
                PartShape::Capsule {
                    a: c.a,
                    b: c.b,
                    radius_m: c.radius,
                }
            }
            Some(k) => {
                let f = &self.fixed_shapes[k];
                match f.geometry {
                    FixedGeometry::Cuboid(c) => PartShape::Box {
                        pose: f.pose,
                        half_extents_m: Vector3::new(c.half_extents.x, c.half_extents.y, c.half_extents.z),
                    },
                    FixedGeometry::Cylinder(c) => PartShape::Cylinder {
                        // parry's cylinder axis is local y; the stored pose turns URDF's z onto it.
                        pose: f.pose,
                        radius_m: c.radius,
                        half_height_m: c.half_height,
                    },
                }
            }
        }
    }

    /// The URDF `<collision name>` of part `part` when it is a named fixed shape or one of the
    /// [`FINGERS`].
    pub fn part_name(&self, part: usize) -> Option<&str> {
        let Some(k) = part.checked_sub(self.capsules.len()) else {
            return (!self.capsules[part].objects).then_some(FINGERS);
        };
        self.fixed_shapes[k].name.as_deref()
    }

    /// Self-collision and inter-arm pairs checked, fixed-shape pairs included.
    pub fn pair_counts(&self) -> (usize, usize) {
        (
            self.self_pairs.len() + self.self_fixed_pairs.len(),
            self.inter_arm_pairs.len() + self.inter_arm_fixed_pairs.len(),
        )
    }

    /// Signed distance between capsule `capsule` and object `object` from the last
    /// [`clearance`](Self::clearance) (m; infinity for objects not in that query and for the [`FINGERS`]; a lower
    /// bound beyond [`set_exact_within_m`](Self::set_exact_within_m)).
    pub fn link_object_m(&self, capsule: usize, object: usize) -> f64 {
        self.link_object_m[capsule * self.max_objects + object]
    }

    /// Fixes each held object of `objects` in its hand's frame at the configuration whose FK
    /// frames are `frames` (the measured one): later queries carry it with the hand. An
    /// object held by an arm without a hand capsule stays where it is.
    pub fn carry(&self, frames: &[Isometry3<f64>], objects: &mut [ObjectBox]) {
        for object in objects {
            let hand = object
                .held_by
                .and_then(|arm| self.hands.get(arm).copied().flatten());
            object.carried = hand.map(|(frame, _)| Carried {
                frame,
                in_hand: frames[frame].inverse() * object.pose,
            });
        }
    }

    /// Distances at the configuration whose FK frames are `frames`, against `objects`
    /// (at most `max_objects`; more are ignored).
    pub fn clearance(&mut self, frames: &[Isometry3<f64>], objects: &[ObjectBox]) -> Clearance {
        self.queries += 1;
        self.place_capsules(frames);
        let mut out = Clearance {
            self_m: f64::INFINITY,
            self_pair: (0, 0),
            inter_arm_m: f64::INFINITY,
            inter_arm_pair: (0, 0),
            object_m: f64::INFINITY,
            object_pair: (0, 0),
        };
        // A full query records each pair's distance: what `keep_pairs_within` culls from.
        let record = !self.culling;
        let index = self.pair_index();
        for (world, fixed) in self.fixed_shape_world.iter_mut().zip(&self.fixed_shapes) {
            *world = pose_to_parry(&(frames[fixed.frame] * fixed.pose));
        }
        let Self {
            world,
            world_spheres: spheres,
            kept,
            culling,
            pair_distance_m: recorded,
            boxes,
            fixed_shapes,
            fixed_shape_world,
            exact_within_m,
            ..
        } = self;
        let exact_within_m = *exact_within_m;
        let (self_pairs, inter_arm_pairs, self_fixed_pairs, inter_arm_fixed_pairs) = if *culling {
            (
                &kept.self_pairs[..],
                &kept.inter_arm_pairs[..],
                &kept.self_fixed_pairs[..],
                &kept.inter_arm_fixed_pairs[..],
            )
        } else {
            (
                &self.self_pairs[..],
                &self.inter_arm_pairs[..],
                &self.self_fixed_pairs[..],
                &self.inter_arm_fixed_pairs[..],
            )
        };
        let capsule_distance = |(i, j): (usize, usize)| {
            let lower_bound = sphere_gap_m(spheres[i], spheres[j]);
            if lower_bound > exact_within_m {
                return lower_bound;
            }
            distance_segment_segment(&Pose::IDENTITY, &world[i].segment, &world[j].segment)
                - world[i].radius
                - world[j].radius
        };
        let capsule_classes = [
            (self_pairs, 0, &mut out.self_m, &mut out.self_pair),
            (
                inter_arm_pairs,
                index.inter_arm,
                &mut out.inter_arm_m,
                &mut out.inter_arm_pair,
            ),
        ];
        for (pairs, offset, distance, closest) in capsule_classes {
            for (k, &pair) in pairs.iter().enumerate() {
                let d = capsule_distance(pair);
                if record {
                    recorded[offset + k] = d;
                }
                if d < *distance {
                    (*distance, *closest) = (d, pair);
                }
            }
        }
        let fixed_from = world.len();
        let fixed_classes = [
            (
                self_fixed_pairs,
                index.self_fixed,
                &mut out.self_m,
                &mut out.self_pair,
            ),
            (
                inter_arm_fixed_pairs,
                index.inter_arm_fixed,
                &mut out.inter_arm_m,
                &mut out.inter_arm_pair,
            ),
        ];
        for (pairs, offset, distance, closest) in fixed_classes {
            for (k, &(c, b)) in pairs.iter().enumerate() {
                let (capsule, sphere) = (&world[c], spheres[c]);
                let pose = &fixed_shape_world[b];
                let d = match &fixed_shapes[b].geometry {
                    FixedGeometry::Cuboid(s) => {
                        boxes.bounded_box_distance_m(capsule, sphere, pose, s, exact_within_m, true)
                    }
                    FixedGeometry::Cylinder(s) => {
                        boxes.bounded_cylinder_distance_m(capsule, sphere, pose, s, exact_within_m)
                    }
                };
                if record {
                    recorded[offset + k] = d;
                }
                if d < *distance {
                    (*distance, *closest) = (d, (c, fixed_from + b));
                }
            }
        }
        (out.object_m, out.object_pair) = self.object_pass(frames, objects, self.object_table, true, record);
        self.pair_distances_current = record;
        out
    }

    fn pair_index(&self) -> PairIndex {
        PairIndex::of(
            (
                self.self_pairs.len(),
                self.inter_arm_pairs.len(),
                self.self_fixed_pairs.len(),
                self.inter_arm_fixed_pairs.len(),
            ),
            self.capsules.len(),
            self.max_objects,
        )
    }

    /// Culls the pairs the next queries compute: until [`keep_all_pairs`](Self::keep_all_pairs),
    /// [`clearance`](Self::clearance) computes only the pairs whose distance in the last
    /// query was at most `within_m` of their class (self, inter-arm, arm–object); the others
    /// are left out of its minima, and the object table is not filled. That last query must
    /// have been a [`clearance`](Self::clearance) not itself culled; otherwise nothing is
    /// culled and this returns false.
    ///
    /// For a caller that knows how far the configurations it queries next lie from that
    /// query's (a pair's distance changes by at most its two sides' motion, as the safety
    /// filter's path check bounds it): a pair further
    /// than its threshold plus that motion cannot come within the threshold, so it cannot
    /// decide, and computing it again is wasted. Allocates nothing.
    pub fn keep_pairs_within(&mut self, within_m: [f64; 3]) -> bool {
        if !self.pair_distances_current {
            return false;
        }
        let index = self.pair_index();
        let Self {
            kept,
            pair_distance_m: d,
            ..
        } = self;
        let keep = |into: &mut Vec<(usize, usize)>, pairs: &[(usize, usize)], offset: usize, within: f64| {
            into.clear();
            into.extend(
                pairs
                    .iter()
                    .enumerate()
                    .filter(|&(k, _)| d[offset + k] <= within)
                    .map(|(_, &pair)| pair),
            );
        };
        keep(&mut kept.self_pairs, &self.self_pairs, 0, within_m[0]);
        keep(
            &mut kept.inter_arm_pairs,
            &self.inter_arm_pairs,
            index.inter_arm,
            within_m[1],
        );
        keep(
            &mut kept.self_fixed_pairs,
            &self.self_fixed_pairs,
            index.self_fixed,
            within_m[0],
        );
        keep(
            &mut kept.inter_arm_fixed_pairs,
            &self.inter_arm_fixed_pairs,
            index.inter_arm_fixed,
            within_m[1],
        );
        kept.object_pairs.clear();
        for c in 0..self.capsules.len() {
            for o in 0..self.max_objects {
                if d[index.object + c * self.max_objects + o] <= within_m[2] {
                    kept.object_pairs.push((c, o));
                }
            }
        }
        self.culling = true;
        true
    }

    /// Ends [`keep_pairs_within`](Self::keep_pairs_within): queries compute every pair again.
    pub fn keep_all_pairs(&mut self) {
        self.culling = false;
    }

    /// The closest points of `pair` (of `class`, as a [`Clearance`] names it) at the
    /// configuration whose FK frames are `frames`, against `objects`. Capsule pairs take them
    /// from the segment–segment closest points (the signed distance is their distance less the
    /// radii, so the same normal holds in penetration); a capsule and a box or cylinder from
    /// GJK, or EPA where they meet. `None` where the pair has no direction (two axes that
    /// cross, shapes that touch exactly) or names no pair of the model. Allocates nothing.
    pub fn witness(
        &mut self,
        frames: &[Isometry3<f64>],
        objects: &[ObjectBox],
        class: PairClass,
        pair: (usize, usize),
    ) -> Option<Witness> {
        let point = |v: Vector| Point3::new(v.x, v.y, v.z);
        let (c, other) = pair;
        let capsule = self.capsules.get(c)?;
        let pose_a = &frames[capsule.frame];
        let (a0, a1) = (to_parry(&(pose_a * capsule.a)), to_parry(&(pose_a * capsule.b)));
        let world_capsule = Capsule::new(a0, a1, capsule.radius);
        let frame_a = capsule.frame;
        let (p1, p2, normal, frame_b) = match class {
            PairClass::Robot if other < self.capsules.len() => {
                let b = &self.capsules[other];
                let pose_b = &frames[b.frame];
                let (b0, b1) = (to_parry(&(pose_b * b.a)), to_parry(&(pose_b * b.b)));
                let (la, lb) = closest_points_segment_segment_with_locations_nD((&a0, &a1), (&b0, &b1));
                let (pa, pb) = (
                    Segment::new(a0, a1).point_at(&la),
                    Segment::new(b0, b1).point_at(&lb),
                );
                let length = (pa - pb).length();
                if length <= 1e-12 {
                    return None;
                }
                (pa, pb, (pa - pb) / length, Some(b.frame))
            }
            PairClass::Robot => {
                let fixed = self.fixed_shapes.get(other - self.capsules.len())?;
                let pose = pose_to_parry(&(frames[fixed.frame] * fixed.pose));
                let (p1, p2, n) = match &fixed.geometry {
                    FixedGeometry::Cuboid(shape) => self.boxes.witness(&world_capsule, &pose, shape)?,
                    FixedGeometry::Cylinder(shape) => self.boxes.witness(&world_capsule, &pose, shape)?,
                };
                (p1, p2, n, Some(fixed.frame))
            }
            PairClass::Object => {
                let object = objects.get(other)?;
                let pose = object
                    .carried
                    .map_or(object.pose, |c| frames[c.frame] * c.in_hand);
                let he = object.half_extents;
                let cuboid = Cuboid::new(Vector::new(he.x, he.y, he.z));
                let (p1, p2, n) = self
                    .boxes
                    .witness(&world_capsule, &pose_to_parry(&pose), &cuboid)?;
                (p1, p2, n, object.carried.map(|c| c.frame))
            }
        };
        Some(Witness {
            point_a: point(p1),
            frame_a,
            point_b: point(p2),
            frame_b,
            normal: Vector3::new(normal.x, normal.y, normal.z),
        })
    }

    /// Per joint, how far from its axis any of the arms' own geometry (link capsules, shapes
    /// fixed to links) can lie ([`Kinematics::bound_lever_arms`]); carried objects are not
    /// included.
    pub fn lever_arm_bounds_m(&self, fk: &Kinematics) -> [f64; JOINT_COUNT] {
        let mut lever_arm_m = [0.0; JOINT_COUNT];
        for c in &self.capsules {
            let extent_m = c.a.coords.norm().max(c.b.coords.norm()) + c.radius;
            fk.bound_lever_arms(c.frame, extent_m, &mut lever_arm_m);
        }
        for f in &self.fixed_shapes {
            let extent_m = f.pose.translation.vector.norm() + f.geometry.bounding_radius_m();
            fk.bound_lever_arms(f.frame, extent_m, &mut lever_arm_m);
        }
        lever_arm_m
    }

    /// Fills only the capsule × object table ([`link_object_m`](Self::link_object_m)) at the
    /// configuration whose FK frames are `frames`: the graph's joint–object edges. A
    /// capsule that meets a box gets 0 there (no penetration depth).
    pub fn object_distances(&mut self, frames: &[Isometry3<f64>], objects: &[ObjectBox]) {
        self.queries += 1;
        self.place_capsules(frames);
        self.object_pass(frames, objects, true, false, false);
        self.pair_distances_current = false;
    }

    /// Arm–object distances (capsules placed): into the table when `table` (else the pairs
    /// that count for no class are skipped), with EPA's penetration depth when `depth` (else
    /// 0 for a capsule that meets a box), each pair that counts recorded when `record`.
    /// While culling only the kept pairs, nothing recorded or tabled. Returns the smallest
    /// distance that counts and its (capsule, object) pair.
    fn object_pass(
        &mut self,
        frames: &[Isometry3<f64>],
        objects: &[ObjectBox],
        table: bool,
        depth: bool,
        record: bool,
    ) -> (f64, (usize, usize)) {
        let mut closest = (f64::INFINITY, (0, 0));
        let n = objects.len().min(self.max_objects);
        for (world, object) in self.object_world.iter_mut().zip(&objects[..n]) {
            let pose = object
                .carried
                .map_or(object.pose, |c| frames[c.frame] * c.in_hand);
            let he = object.half_extents;
            *world = (pose_to_parry(&pose), Cuboid::new(Vector::new(he.x, he.y, he.z)));
        }
        if self.culling {
            for &(c, o) in &self.kept.object_pairs {
                if o >= n {
                    continue;
                }
                let (box_pose, cuboid) = &self.object_world[o];
                let d = self.boxes.bounded_box_distance_m(
                    &self.world[c],
                    self.world_spheres[c],
                    box_pose,
                    cuboid,
                    self.exact_within_m,
                    depth,
                );
                if d < closest.0 {
                    closest = (d, (c, o));
                }
            }
            return closest;
        }
        if table {
            self.link_object_m.fill(f64::INFINITY);
        }
        let index = self.pair_index();
        if record {
            self.pair_distance_m[index.object..index.end].fill(f64::INFINITY);
        }
        for (o, object) in objects[..n].iter().enumerate() {
            let (box_pose, cuboid) = &self.object_world[o];
            let holder = object
                .held_by
                .and_then(|arm| Some((arm, self.hands.get(arm).copied().flatten()?.1)));
            for c in 0..self.capsules.len() {
                let capsule = &self.capsules[c];
                let next_to_holder = holder.is_some_and(|(arm, hand)| {
                    capsule.arm == arm && capsule.chain_position.abs_diff(hand) < MIN_CHAIN_SEPARATION
                });
                if !capsule.objects || next_to_holder {
                    continue;
                }
                let exempt = object.target && capsule.near_hand;
                if exempt && !table {
                    continue;
                }
                let d = self.boxes.bounded_box_distance_m(
                    &self.world[c],
                    self.world_spheres[c],
                    box_pose,
                    cuboid,
                    self.exact_within_m,
                    depth,
                );
                if table {
                    self.link_object_m[c * self.max_objects + o] = d;
                }
                if !exempt {
                    if record {
                        self.pair_distance_m[index.object + c * self.max_objects + o] = d;
                    }
                    if d < closest.0 {
                        closest = (d, (c, o));
                    }
                }
            }
        }
        closest
    }

    /// World segments and bounding spheres of the capsules at `frames`.
    fn place_capsules(&mut self, frames: &[Isometry3<f64>]) {
        for ((world, sphere), c) in self
            .world
            .iter_mut()
            .zip(&mut self.world_spheres)
            .zip(&self.capsules)
        {
            let pose = &frames[c.frame];
            world.segment = Segment::new(to_parry(&(pose * c.a)), to_parry(&(pose * c.b)));
            let s = &world.segment;
            *sphere = ((s.a + s.b) * 0.5, (s.b - s.a).length() * 0.5 + c.radius);
        }
    }
}
