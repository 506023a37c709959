//! The spatio-temporal graph window (paper §4.2) and the perturbation metric δ_v (§4.3,
//! eq. 1).
//!
//! One [`GraphStep`] per planning cycle: joint nodes for `link1..link7` and the grasp frame of
//! each arm (16 nodes, fixed slots), object nodes from the priors, typed edges. The
//! [`GraphWindow`] keeps the last W steps in a ring; temporal edges are implicit — node
//! identity across steps (joint slot, or object id).
//!
//! Node features (raw; the network normalizes them with the model's statistics):
//! - joint (12): world pose `[x y z roll pitch yaw]` (f⁴), arm flag f⁵, joint index / 7,
//!   sin q, cos q, q̇ — for the grasp node: gripper width / 0.08 and, with
//!   [`GraphSettings::grasp_offset`], the horizontal distance and height (m) to the nearest
//!   graspable object, else 0, 0 — and 1 (bias).
//! - object (24): position, quaternion `[qx qy qz qw]`, box f¹, affordances f² (8), target
//!   f³, alignment α, confidence.
//!
//! Hand geometry (every step, [`HAND_GEOMETRY_DIMS`]; the readout reads it when the model was
//! trained with `hand_geometry`): per arm, the vector from its grasp frame to the graspable
//! object nearest the arm's base (the part on its side of a shared object), in the grasp
//! frame, and that object's yaw against the fingers as a continuous encoding — see
//! [`hand_geometry`].
//!
//! Edges: joint–joint (the chain link1–…–link7–grasp of each arm, both directions, plus the
//! inter-arm coupling grasp₀–grasp₁), joint–object (capsule–box distance below
//! `operating_distance_m`, weight `1 − d/d_op`, both directions, typed by direction),
//! object–object (centre distance below `2·d_op`, or both task targets).

// Row-major buffers indexed in parallel: index loops read better than zipped iterators.
#![allow(clippy::needless_range_loop)]

use dgv_ipc::codes::Affordance;
use dgv_ipc::limits::{ARM_COUNT, JOINTS_PER_ARM, JOINT_COUNT};
use dgv_ipc::{JointState, ObjectPrior, PerceptionPriors};
use nalgebra::Isometry3;

use dgv_robot::collision::{CollisionModel, ObjectBox};
use dgv_robot::kinematics::{pose_xyz_rpy, Kinematics};

/// Feature-layout version, stored in model files.
pub const FEATURE_SPEC_VERSION: u32 = 1;
/// Joint nodes per arm: link1..link7 and the grasp frame.
pub const JOINT_NODES_PER_ARM: usize = JOINTS_PER_ARM + 1;
/// Joint nodes of both arms.
pub const JOINT_NODES: usize = ARM_COUNT * JOINT_NODES_PER_ARM;
/// Joint node feature width.
pub const JOINT_FEATURES: usize = 12;
/// Object node feature width.
pub const OBJECT_FEATURES: usize = 24;
/// Hand-geometry values per arm: the grasp frame → the arm's graspable object vector (3, in the
/// grasp frame, over [`HAND_GEOMETRY_SCALE_M`]), then sin and cos of twice the object's yaw
/// relative to the grasp frame's x axis (2).
pub const HAND_GEOMETRY_PER_ARM: usize = 5;
/// Hand-geometry values of both arms.
pub const HAND_GEOMETRY_DIMS: usize = ARM_COUNT * HAND_GEOMETRY_PER_ARM;
/// The hand-geometry vector's unit (m): 1 is 10 cm.
pub const HAND_GEOMETRY_SCALE_M: f64 = 0.1;
/// Bound on each hand-geometry vector component (in [`HAND_GEOMETRY_SCALE_M`] units: 1 m).
pub const HAND_GEOMETRY_LIMIT: f32 = 10.0;
/// δ_v of an object that appeared or vanished.
pub const DELTA_APPEARED: f64 = f64::INFINITY;

/// Edge types of the typed spatial GCN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum EdgeKind {
    /// Kinematic chain and inter-arm coupling.
    JointJoint = 0,
    /// Message from an object to a joint.
    ObjectToJoint = 1,
    /// Message from a joint to an object.
    JointToObject = 2,
    /// Proximity / semantic relation between objects.
    ObjectObject = 3,
}

/// Number of [`EdgeKind`]s.
pub const EDGE_KINDS: usize = 4;

/// A directed, weighted edge `src → dst` (node indices: joints `0..16`, objects from 16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Sender.
    pub src: u16,
    /// Receiver.
    pub dst: u16,
    /// Type.
    pub kind: EdgeKind,
    /// Weight in (0, 1].
    pub weight: f32,
}

/// One spatial graph.
#[derive(Debug, Clone)]
pub struct GraphStep {
    /// Joint features, `[JOINT_NODES × JOINT_FEATURES]`.
    pub joint_features: Vec<f32>,
    /// Object features, `[max_objects × OBJECT_FEATURES]`; the first `object_count` rows valid.
    pub object_features: Vec<f32>,
    /// Object track ids.
    pub object_ids: Vec<u32>,
    /// Valid objects.
    pub object_count: usize,
    /// Objects whose δ_v exceeded τ (or that appeared) and got the GAT local update.
    pub perturbed: Vec<bool>,
    /// Edges.
    pub edges: Vec<Edge>,
    /// Objects that vanished since the previous step.
    pub vanished: usize,
    /// Per arm, the grasp frame against its graspable object (see [`hand_geometry`]).
    pub hand_geometry: [f32; HAND_GEOMETRY_DIMS],
    /// Per arm, that graspable object (its index among this step's objects), `None` without
    /// one.
    pub hand_objects: [Option<usize>; ARM_COUNT],
}

impl GraphStep {
    fn new(max_objects: usize) -> Self {
        let n = JOINT_NODES + max_objects;
        Self {
            joint_features: vec![0.0; JOINT_NODES * JOINT_FEATURES],
            object_features: vec![0.0; max_objects * OBJECT_FEATURES],
            object_ids: vec![0; max_objects],
            object_count: 0,
            perturbed: vec![false; max_objects],
            edges: Vec::with_capacity(n * n),
            vanished: 0,
            hand_geometry: [0.0; HAND_GEOMETRY_DIMS],
            hand_objects: [None; ARM_COUNT],
        }
    }

    /// Nodes in this step.
    pub fn node_count(&self) -> usize {
        JOINT_NODES + self.object_count
    }

    /// Features of object `o`.
    pub fn object(&self, o: usize) -> &[f32] {
        &self.object_features[o * OBJECT_FEATURES..(o + 1) * OBJECT_FEATURES]
    }

    /// Slot of the object with track id `id`.
    pub fn find_object(&self, id: u32) -> Option<usize> {
        self.object_ids[..self.object_count].iter().position(|&i| i == id)
    }

    /// Number of perturbed objects.
    pub fn perturbed_count(&self) -> usize {
        self.perturbed[..self.object_count].iter().filter(|&&p| p).count()
    }
}

/// Raw object features (see the module docs).
pub fn object_features(prior: &ObjectPrior, out: &mut [f32]) {
    let mut k = 0;
    let mut put = |v: f64| {
        out[k] = v as f32;
        k += 1;
    };
    prior.pose.iter().for_each(|&v| put(v));
    prior.box_m.iter().for_each(|&v| put(v));
    prior.affordance.iter().for_each(|&v| put(v));
    put(prior.target as f64);
    put(prior.alignment);
    put(prior.confidence);
}

/// The perturbation metric δ_v of eq. (1) between two object feature rows:
/// ‖p_t − p_{t−1}‖ + ‖f¹_t − f¹_{t−1}‖ + ‖f²_t − f²_{t−1}‖ + |f³_t − f³_{t−1}| + |α_t − α_{t−1}|.
/// p is position and quaternion; the quaternion term uses the closer of q and −q (the same
/// rotation).
pub fn perturbation_metric(now: &[f32], before: &[f32]) -> f64 {
    let norm = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| ((x - y) as f64).powi(2))
            .sum::<f64>()
    };
    let position = norm(&now[0..3], &before[0..3]);
    let q_same = norm(&now[3..7], &before[3..7]);
    let q_flip: f64 = now[3..7]
        .iter()
        .zip(&before[3..7])
        .map(|(x, y)| ((x + y) as f64).powi(2))
        .sum();
    let pose = (position + q_same.min(q_flip)).sqrt();
    let box_term = norm(&now[7..13], &before[7..13]).sqrt();
    let affordance = norm(&now[13..21], &before[13..21]).sqrt();
    let target = ((now[21] - before[21]) as f64).abs();
    let alignment = ((now[22] - before[22]) as f64).abs();
    pose + box_term + affordance + target + alignment
}

/// How a step is built (the ablation switches that act on the graph).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphSettings {
    /// Perturbation threshold τ.
    pub perturbation_threshold: f64,
    /// Joint–object edge distance (m).
    pub operating_distance_m: f64,
    /// Local subgraph update (DSG). Off: a perturbed object keeps its previous node (and an
    /// appeared one stays out, a vanished one stays in) until the next periodic rebuild.
    pub local_update: bool,
    /// Joint–object edges (JOC).
    pub joint_object_edges: bool,
    /// Joint velocities in the joint nodes' features (off: zeroed).
    pub joint_velocity: bool,
    /// The grasp nodes' features 9 and 10: horizontal distance and height (m) to the nearest
    /// graspable object (off: zero).
    pub grasp_offset: bool,
    /// Steps between full rebuilds when `local_update` is off.
    pub rebuild_period: u64,
}

fn object_box(features: &[f32]) -> ObjectBox {
    let mut prior = ObjectPrior::zeroed();
    for i in 0..7 {
        prior.pose[i] = features[i] as f64;
    }
    for i in 0..6 {
        prior.box_m[i] = features[7 + i] as f64;
    }
    prior.target = (features[21] > 0.5) as u8;
    ObjectBox::from_prior(&prior)
}

/// Joint-node frame and capsule of every joint node.
#[derive(Debug, Clone)]
struct JointNodeMap {
    frame: [usize; JOINT_NODES],
    /// Each arm's base frame (`arm{a}_link0`).
    base: [usize; ARM_COUNT],
    capsule: [Option<usize>; JOINT_NODES],
}

/// The ring of the last W steps and everything needed to build the next one.
pub struct GraphWindow {
    steps: Vec<GraphStep>,
    /// Index of the newest step in `steps`.
    newest: usize,
    /// Steps pushed so far.
    pushed: u64,
    settings: GraphSettings,
    nodes: JointNodeMap,
    boxes: Vec<ObjectBox>,
    scratch: GraphStep,
}

impl GraphWindow {
    /// A window of `window` steps for up to `max_objects` objects.
    pub fn new(
        window: usize,
        max_objects: usize,
        settings: GraphSettings,
        fk: &Kinematics,
        collision: &CollisionModel,
    ) -> Self {
        let mut frame = [0; JOINT_NODES];
        let mut capsule = [None; JOINT_NODES];
        let base = core::array::from_fn(|arm| {
            let name = format!("arm{arm}_link0");
            fk.frame_index(&name)
                .unwrap_or_else(|| panic!("kinematics has frame {name}"))
        });
        for arm in 0..ARM_COUNT {
            for j in 0..JOINT_NODES_PER_ARM {
                let name = if j < JOINTS_PER_ARM {
                    format!("arm{arm}_link{}", j + 1)
                } else {
                    format!("arm{arm}_grasp")
                };
                let capsule_link = if j < JOINTS_PER_ARM {
                    name.clone()
                } else {
                    format!("arm{arm}_hand")
                };
                let node = arm * JOINT_NODES_PER_ARM + j;
                frame[node] = fk
                    .frame_index(&name)
                    .unwrap_or_else(|| panic!("kinematics has frame {name}"));
                let capsule_frame = fk.frame_index(&capsule_link);
                capsule[node] = (0..collision.capsule_count())
                    .find(|&c| Some(collision.capsule_frame(c)) == capsule_frame);
            }
        }
        Self {
            steps: (0..window).map(|_| GraphStep::new(max_objects)).collect(),
            newest: 0,
            pushed: 0,
            settings,
            nodes: JointNodeMap { frame, base, capsule },
            boxes: Vec::with_capacity(max_objects),
            scratch: GraphStep::new(max_objects),
        }
    }

    /// Window length W.
    pub fn capacity(&self) -> usize {
        self.steps.len()
    }

    /// Steps held (≤ W).
    pub fn len(&self) -> usize {
        (self.pushed as usize).min(self.steps.len())
    }

    /// No step yet.
    pub fn is_empty(&self) -> bool {
        self.pushed == 0
    }

    /// Steps pushed since the start (or the last [`clear`](Self::clear)).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// The step `lag` cycles ago (0: newest).
    pub fn step(&self, lag: usize) -> &GraphStep {
        assert!(lag < self.len(), "lag {lag} beyond the window");
        let w = self.steps.len();
        &self.steps[(self.newest + w - lag) % w]
    }

    /// Ring slot of the step `lag` cycles ago (stable while the step is in the window).
    pub fn slot(&self, lag: usize) -> usize {
        let w = self.steps.len();
        (self.newest + w - lag) % w
    }

    /// Forgets every step (task reset).
    pub fn clear(&mut self) {
        self.pushed = 0;
    }

    /// Builds the next step from the measured state, its FK `frames` and the current priors,
    /// and pushes it (dropping the oldest when full). `collision` is left holding the
    /// link–object distances of the new step.
    pub fn push(
        &mut self,
        state: &JointState,
        frames: &[Isometry3<f64>],
        priors: Option<&PerceptionPriors>,
        collision: &mut CollisionModel,
    ) -> &GraphStep {
        let s = self.settings;
        let has_previous = self.pushed > 0;
        let previous_slot = self.newest;
        let rebuild = s.local_update || self.pushed.is_multiple_of(s.rebuild_period.max(1));
        // Built in the scratch step, then swapped into the ring: no allocation.
        let next = &mut self.scratch;
        next.edges.clear();
        next.vanished = 0;

        // Joint nodes.
        for node in 0..JOINT_NODES {
            let arm = node / JOINT_NODES_PER_ARM;
            let j = node % JOINT_NODES_PER_ARM;
            let pose = pose_xyz_rpy(&frames[self.nodes.frame[node]]);
            let f = &mut next.joint_features[node * JOINT_FEATURES..(node + 1) * JOINT_FEATURES];
            for (slot, v) in f.iter_mut().zip(pose) {
                *slot = v as f32;
            }
            f[6] = arm as f32;
            f[7] = j as f32 / JOINTS_PER_ARM as f32;
            if j < JOINTS_PER_ARM {
                let q = state.position_rad[arm * JOINTS_PER_ARM + j];
                f[8] = q.sin() as f32;
                f[9] = q.cos() as f32;
                f[10] = if s.joint_velocity {
                    state.velocity_rad_s[arm * JOINTS_PER_ARM + j] as f32
                } else {
                    0.0
                };
            } else {
                f[8] = (state.gripper_width_m[arm] / crate::hold::GRIPPER_OPEN_WIDTH_M) as f32;
                f[9] = 0.0;
                f[10] = 0.0;
            }
            f[11] = 1.0;
        }

        // Object nodes: new observations, δ_v against the previous step, DSG policy.
        let previous = has_previous.then(|| &self.steps[previous_slot]);
        let mut count = 0;
        let capacity = next.object_ids.len();
        let mut row = [0.0f32; OBJECT_FEATURES];
        for prior in priors.map_or(&[][..], |p| p.objects()) {
            if count == capacity {
                break;
            }
            object_features(prior, &mut row);
            let before = previous.and_then(|p| p.find_object(prior.id).map(|o| p.object(o)));
            let delta = before.map_or(DELTA_APPEARED, |b| perturbation_metric(&row, b));
            let perturbed = has_previous && delta > s.perturbation_threshold;
            let take_new = !perturbed || rebuild;
            if !take_new && before.is_none() {
                continue; // w/o DSG: an appeared object waits for the rebuild
            }
            let source: &[f32] = if take_new {
                &row
            } else {
                before.expect("checked above")
            };
            next.object_features[count * OBJECT_FEATURES..(count + 1) * OBJECT_FEATURES]
                .copy_from_slice(source);
            next.object_ids[count] = prior.id;
            next.perturbed[count] = perturbed && s.local_update;
            count += 1;
        }
        if let Some(p) = previous {
            for o in 0..p.object_count {
                let id = p.object_ids[o];
                if next.object_ids[..count].contains(&id) {
                    continue;
                }
                let still_listed = priors.is_some_and(|pr| pr.objects().iter().any(|x| x.id == id));
                if still_listed {
                    continue; // skipped above (w/o DSG, not yet rebuilt): nothing to carry
                }
                next.vanished += 1;
                if !rebuild && count < capacity {
                    // w/o DSG: a vanished object lingers until the rebuild.
                    next.object_features[count * OBJECT_FEATURES..(count + 1) * OBJECT_FEATURES]
                        .copy_from_slice(p.object(o));
                    next.object_ids[count] = id;
                    next.perturbed[count] = false;
                    count += 1;
                }
            }
        }
        next.object_count = count;
        if s.grasp_offset {
            for arm in 0..ARM_COUNT {
                let node = arm * JOINT_NODES_PER_ARM + JOINTS_PER_ARM;
                let [horizontal_m, height_m] = grasp_offset_m(next, node);
                next.joint_features[node * JOINT_FEATURES + 9] = horizontal_m;
                next.joint_features[node * JOINT_FEATURES + 10] = height_m;
            }
        }

        for arm in 0..ARM_COUNT {
            let grasp = &frames[self.nodes.frame[arm * JOINT_NODES_PER_ARM + JOINTS_PER_ARM]];
            let base = &frames[self.nodes.base[arm]];
            let (object, geometry) = hand_geometry(grasp, base, next);
            next.hand_objects[arm] = object;
            next.hand_geometry[arm * HAND_GEOMETRY_PER_ARM..(arm + 1) * HAND_GEOMETRY_PER_ARM]
                .copy_from_slice(&geometry);
        }

        // Edges.
        self.boxes.clear();
        for o in 0..count {
            self.boxes.push(object_box(next.object(o)));
        }
        if s.joint_object_edges {
            collision.object_distances(frames, &self.boxes);
        }
        let chain_edge = |edges: &mut Vec<Edge>, a: usize, b: usize| {
            for (src, dst) in [(a, b), (b, a)] {
                edges.push(Edge {
                    src: src as u16,
                    dst: dst as u16,
                    kind: EdgeKind::JointJoint,
                    weight: 1.0,
                });
            }
        };
        for arm in 0..ARM_COUNT {
            for j in 0..JOINT_NODES_PER_ARM - 1 {
                let base = arm * JOINT_NODES_PER_ARM;
                chain_edge(&mut next.edges, base + j, base + j + 1);
            }
        }
        chain_edge(&mut next.edges, JOINT_NODES_PER_ARM - 1, JOINT_NODES - 1);
        let d_op = s.operating_distance_m;
        if s.joint_object_edges {
            for node in 0..JOINT_NODES {
                let Some(c) = self.nodes.capsule[node] else {
                    continue;
                };
                for o in 0..count {
                    let d = collision.link_object_m(c, o);
                    if d < d_op {
                        let weight = (1.0 - d.max(0.0) / d_op) as f32;
                        let object = (JOINT_NODES + o) as u16;
                        next.edges.push(Edge {
                            src: object,
                            dst: node as u16,
                            kind: EdgeKind::ObjectToJoint,
                            weight,
                        });
                        next.edges.push(Edge {
                            src: node as u16,
                            dst: object,
                            kind: EdgeKind::JointToObject,
                            weight,
                        });
                    }
                }
            }
        }
        for a in 0..count {
            for b in 0..count {
                if a == b {
                    continue;
                }
                let (fa, fb) = (next.object(a), next.object(b));
                let d = (((fa[0] - fb[0]).powi(2) + (fa[1] - fb[1]).powi(2) + (fa[2] - fb[2]).powi(2))
                    as f64)
                    .sqrt();
                let both_targets = fa[21] > 0.5 && fb[21] > 0.5;
                if d < 2.0 * d_op || both_targets {
                    let weight = if both_targets {
                        1.0
                    } else {
                        (1.0 - d / (2.0 * d_op)) as f32
                    };
                    next.edges.push(Edge {
                        src: (JOINT_NODES + b) as u16,
                        dst: (JOINT_NODES + a) as u16,
                        kind: EdgeKind::ObjectObject,
                        weight: weight.max(1e-3),
                    });
                }
            }
        }

        // Into the ring: the slot after the newest (the oldest when full) becomes the newest.
        let w = self.steps.len();
        let slot = if self.pushed == 0 {
            0
        } else {
            (self.newest + 1) % w
        };
        std::mem::swap(&mut self.scratch, &mut self.steps[slot]);
        self.newest = slot;
        self.pushed += 1;
        &self.steps[slot]
    }
}

/// Farthest a grasp offset reaches (m): the value without a graspable object in view.
pub const GRASP_OFFSET_LIMIT_M: f32 = 1.0;

/// The grasp frame of joint node `node` against the nearest object whose `graspable`
/// affordance is at least 0.5: `[horizontal distance, height above it]` (m), each clamped to
/// [`GRASP_OFFSET_LIMIT_M`]; `[limit, 0]` without one. Read from the step's joint and object
/// features (objects already in place).
fn grasp_offset_m(step: &GraphStep, node: usize) -> [f32; 2] {
    let hand = &step.joint_features[node * JOINT_FEATURES..node * JOINT_FEATURES + 3];
    let Some(o) = nearest_graspable(step, [hand[0], hand[1], hand[2]]) else {
        return [GRASP_OFFSET_LIMIT_M, 0.0];
    };
    let f = step.object(o);
    let (dx, dy, dz) = (hand[0] - f[0], hand[1] - f[1], hand[2] - f[2]);
    let limit = GRASP_OFFSET_LIMIT_M;
    [(dx * dx + dy * dy).sqrt().min(limit), dz.clamp(-limit, limit)]
}

/// The object of `step` (objects in place) nearest `point` (m, world) by centre distance among
/// those whose `graspable` affordance is at least 0.5; the first of equals.
fn nearest_graspable(step: &GraphStep, point: [f32; 3]) -> Option<usize> {
    let graspable = 13 + Affordance::Graspable as usize;
    let mut nearest = None;
    let mut best = f32::INFINITY;
    for o in 0..step.object_count {
        let f = step.object(o);
        if f[graspable] < 0.5 {
            continue;
        }
        let (dx, dy, dz) = (point[0] - f[0], point[1] - f[1], point[2] - f[2]);
        let distance = (dx * dx + dy * dy + dz * dz).sqrt();
        if distance < best {
            best = distance;
            nearest = Some(o);
        }
    }
    nearest
}

/// One arm's hand geometry: the grasp frame `grasp` against the object of `step` (objects in
/// place) nearest the arm's base frame `base`, by centre distance, among those whose
/// `graspable` affordance is at least 0.5. Measured from the base, not the hand, so each arm
/// keeps the part on its own side of a shared object (a handle half, a pot handle) whichever
/// part its hand passes nearer on the way.
/// `[x, y, z]`: the object's centre in the grasp frame over [`HAND_GEOMETRY_SCALE_M`], each
/// clamped to ±[`HAND_GEOMETRY_LIMIT`]; then `sin 2Δψ, cos 2Δψ`, Δψ the yaw (about world z)
/// of the object's x axis minus that of the grasp frame's x axis. Doubling the angle makes the
/// encoding continuous and blind to half turns, which neither a box nor the two fingers can
/// tell apart. All zero without a graspable object (a pair `sin, cos = 0, 0` no angle gives).
/// Returned beside it: that object's index in `step`, `None` without one.
///
/// ```
/// use dgv_core::dgv::graph::hand_geometry_of;
/// use nalgebra::{Isometry3, Translation3, UnitQuaternion};
/// // A hand 10 cm above an object turned 90° from it: straight below, 2Δψ = 180°.
/// let hand = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
/// let g = hand_geometry_of(&hand, [0.0, 0.0, 0.0], [0.0, 0.0, 0.7071068, 0.7071068]);
/// assert!((g[2] + 1.0).abs() < 1e-6 && g[0].abs() < 1e-6);
/// assert!(g[3].abs() < 1e-6 && (g[4] + 1.0).abs() < 1e-6);
/// ```
pub fn hand_geometry(
    grasp: &Isometry3<f64>,
    base: &Isometry3<f64>,
    step: &GraphStep,
) -> (Option<usize>, [f32; HAND_GEOMETRY_PER_ARM]) {
    let origin = base.translation.vector.map(|v| v as f32);
    let Some(o) = nearest_graspable(step, [origin.x, origin.y, origin.z]) else {
        return (None, [0.0; HAND_GEOMETRY_PER_ARM]);
    };
    let f = step.object(o);
    let position = [f[0] as f64, f[1] as f64, f[2] as f64];
    let quaternion = [f[3] as f64, f[4] as f64, f[5] as f64, f[6] as f64];
    (Some(o), hand_geometry_of(grasp, position, quaternion))
}

/// [`hand_geometry`] of one object at `position` (m, world) with orientation `quaternion`
/// `[qx qy qz qw]`.
pub fn hand_geometry_of(
    grasp: &Isometry3<f64>,
    position: [f64; 3],
    quaternion: [f64; 4],
) -> [f32; HAND_GEOMETRY_PER_ARM] {
    let world = nalgebra::Vector3::from(position) - grasp.translation.vector;
    let local = grasp.rotation.inverse_transform_vector(&world);
    let [qx, qy, qz, qw] = quaternion;
    let object = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
    let yaw = |axis: nalgebra::Vector3<f64>| axis.y.atan2(axis.x);
    let relative = yaw(object * nalgebra::Vector3::x()) - yaw(grasp.rotation * nalgebra::Vector3::x());
    let limit = HAND_GEOMETRY_LIMIT;
    let unit = |v: f64| ((v / HAND_GEOMETRY_SCALE_M) as f32).clamp(-limit, limit);
    [
        unit(local.x),
        unit(local.y),
        unit(local.z),
        (2.0 * relative).sin() as f32,
        (2.0 * relative).cos() as f32,
    ]
}

/// Joint index of the 14 arm joints for joint node `node`, `None` for grasp nodes.
pub fn joint_of_node(node: usize) -> Option<usize> {
    let j = node % JOINT_NODES_PER_ARM;
    (j < JOINTS_PER_ARM).then(|| (node / JOINT_NODES_PER_ARM) * JOINTS_PER_ARM + j)
}

const _: () = assert!(JOINT_COUNT == ARM_COUNT * JOINTS_PER_ARM);
