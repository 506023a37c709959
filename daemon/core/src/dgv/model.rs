//! The model file: a safetensors file of f32 tensors plus metadata (`dgv.*` keys) giving the
//! dimensions, the variant and the feature-spec version. Names and shapes are checked against
//! what the spec implies; any mismatch is a [`ModelError`] naming the tensor or key.
//!
//! Tensor names (weights are `[out, in]`, the candle / PyTorch layout):
//! `encoder.joint.{weight,bias}`, `encoder.object.{weight,bias}`, `gat.weight`,
//! `gat.attention` (`[2D]`), `gcn.{l}.{self,joint_joint,object_to_joint,joint_to_object,
//! object_object}.weight`, `gcn.{l}.bias`, `temporal.{query,key,value,output}.weight`,
//! `temporal.lag` (`[W, D]`), `readout.object_score.weight` (`[1, D]`),
//! `decoder.hidden.{weight,bias}`, `decoder.output.{weight,bias}`,
//! `refine.hidden.{weight,bias}`, `refine.output.{weight,bias}`, the Bernoulli gripper head
//! `gripper.{weight,bias}` (`dgv.gripper = bernoulli` only), and the normalization
//! statistics `norm.{joint,object,action}.{mean,std}`. The MLP-BC baseline
//! (`dgv.architecture = mlp_bc`) has `mlp.input.{weight,bias}` and `mlp.hidden.{weight,bias}`
//! instead of the graph network's tensors.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::Path;

use super::graph::{FEATURE_SPEC_VERSION, HAND_GEOMETRY_DIMS, JOINT_FEATURES, JOINT_NODES, OBJECT_FEATURES};

/// Per-step action dimensions: 14 joint increments + 2 gripper commands.
pub const ACTION_DIMS: usize = 16;
/// Proprioceptive inputs appended to the readout: 14 joint positions + 2 gripper widths.
pub const PROPRIO_DIMS: usize = 16;

/// Object slots of the MLP-BC baseline's flattened input (objects beyond are left out).
pub const MLP_OBJECT_SLOTS: usize = 4;

/// What computes the readout the GMM head decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Architecture {
    /// The DGV graph network (encoders, GAT, typed GCN, temporal attention, pooling).
    Dgv,
    /// The MLP-BC baseline: the newest step's normalized joint features, the first
    /// [`MLP_OBJECT_SLOTS`] objects' features (zero-padded) and the proprioception, flattened,
    /// through two ReLU layers of width `hidden`; same GMM head and refinement.
    MlpBc,
}

impl Architecture {
    /// The metadata value.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dgv => "dgv",
            Self::MlpBc => "mlp_bc",
        }
    }
}

/// Dimensions and variant of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelSpec {
    /// What computes the readout (the DGV network or the MLP-BC baseline).
    pub architecture: Architecture,
    /// Hidden width D.
    pub hidden: usize,
    /// Spatial GCN layers L.
    pub layers: usize,
    /// Longest window W the lag table covers.
    pub window: usize,
    /// GMM modes M (1: the w/o DA ablation).
    pub modes: usize,
    /// Action chunk length H (steps of one planning period).
    pub horizon: usize,
    /// Hidden width of the decoder and refinement MLPs.
    pub decoder_hidden: usize,
    /// Temporal self-attention (off: the w/o STG ablation).
    pub temporal: bool,
    /// GAT local subgraph update (off: w/o DSG).
    pub local_update: bool,
    /// Joint–object edges (off: w/o JOC).
    pub joint_object_edges: bool,
    /// Joint velocities in the joint nodes' features (off: zeroed). Files without the key
    /// were trained with them.
    pub joint_velocity: bool,
    /// Each grasp node carries its offset to the nearest graspable object (features 9 and 10:
    /// horizontal distance and height above it, m). Files without the key were trained
    /// without it.
    pub grasp_offset: bool,
    /// The readout also gets each arm's grasp node in a slot of its own and both hands'
    /// geometry against their graspable objects (each nearest its arm's base)
    /// ([`GraphStep::hand_geometry`](super::graph::GraphStep::hand_geometry)); MLP-BC gets the
    /// geometry appended to its input. Files without the key were trained without it.
    pub hand_geometry: bool,
    /// The gripper commands come from a Bernoulli head of their own (`gripper.{weight,bias}`,
    /// one logit per arm and chunk step, trained with cross-entropy): the command is closed
    /// (1) where the logit is ≥ 0, else open (0). Off: the GMM's gripper dimensions, clamped
    /// to [0, 1]. Files without the key (`dgv.gripper`) use the GMM's.
    pub bernoulli_gripper: bool,
    /// ReLU layers of width `decoder_hidden` between the DGV graph readout and the heads
    /// (`readout.mlp.{i}.{weight,bias}`); 0 feeds the concatenated readout to the heads
    /// directly. MLP-BC has its own two layers and takes 0. Files without the key
    /// (`dgv.readout_layers`) have none.
    pub readout_layers: usize,
    /// The readout also gets, per arm, the embedding of its graspable object (the one
    /// its hand geometry describes; zeros without one) in a slot of its own (DGV only). Files
    /// without the key (`dgv.object_slots`) were trained without it.
    pub object_slots: bool,
}

/// Most readout layers a model file may declare.
pub const MAX_READOUT_LAYERS: usize = 4;

impl ModelSpec {
    /// Width of what the heads read: the graph readout ([`Self::graph_readout`]) or, with
    /// readout layers, the last of them (DGV); the last hidden layer (MLP-BC).
    pub fn readout(&self) -> usize {
        match self.architecture {
            Architecture::Dgv if self.readout_layers > 0 => self.decoder_hidden,
            Architecture::Dgv => self.graph_readout(),
            Architecture::MlpBc => self.hidden,
        }
    }

    /// Width of the DGV graph readout before the readout layers: arm-0 joints, arm-1 joints,
    /// pooled objects, proprioception, with `hand_geometry` the two grasp nodes and the hand
    /// geometry, with `object_slots` each arm's graspable object (0 for MLP-BC).
    pub fn graph_readout(&self) -> usize {
        match self.architecture {
            Architecture::Dgv => {
                let geometry = if self.hand_geometry {
                    2 * self.hidden + HAND_GEOMETRY_DIMS
                } else {
                    0
                };
                let objects = if self.object_slots { 2 * self.hidden } else { 0 };
                3 * self.hidden + PROPRIO_DIMS + geometry + objects
            }
            Architecture::MlpBc => 0,
        }
    }

    /// Width of the MLP-BC baseline's flattened input.
    pub fn mlp_input(&self) -> usize {
        let geometry = if self.hand_geometry { HAND_GEOMETRY_DIMS } else { 0 };
        JOINT_NODES * JOINT_FEATURES + MLP_OBJECT_SLOTS * OBJECT_FEATURES + PROPRIO_DIMS + geometry
    }

    /// Flattened action chunk length H · 16.
    pub fn action_len(&self) -> usize {
        self.horizon * ACTION_DIMS
    }

    /// Logits of the Bernoulli gripper head: one per arm and chunk step (`[H × 2]`).
    pub fn gripper_logits(&self) -> usize {
        self.horizon * dgv_ipc::limits::ARM_COUNT
    }

    /// Decoder output: M logits, M means, M log-std vectors.
    pub fn decoder_out(&self) -> usize {
        self.modes * (1 + 2 * self.action_len())
    }

    /// Every tensor the spec implies, with its shape.
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let d = self.hidden;
        let mut t: Vec<(String, Vec<usize>)> = Vec::new();
        if self.architecture == Architecture::MlpBc {
            t.push(("mlp.input.weight".into(), vec![d, self.mlp_input()]));
            t.push(("mlp.input.bias".into(), vec![d]));
            t.push(("mlp.hidden.weight".into(), vec![d, d]));
            t.push(("mlp.hidden.bias".into(), vec![d]));
        } else {
            t.extend([
                ("encoder.joint.weight".into(), vec![d, JOINT_FEATURES]),
                ("encoder.joint.bias".into(), vec![d]),
                ("encoder.object.weight".into(), vec![d, OBJECT_FEATURES]),
                ("encoder.object.bias".into(), vec![d]),
                ("gat.weight".into(), vec![d, d]),
                ("gat.attention".into(), vec![2 * d]),
            ]);
            for l in 0..self.layers {
                for kind in [
                    "self",
                    "joint_joint",
                    "object_to_joint",
                    "joint_to_object",
                    "object_object",
                ] {
                    t.push((format!("gcn.{l}.{kind}.weight"), vec![d, d]));
                }
                t.push((format!("gcn.{l}.bias"), vec![d]));
            }
            for p in ["query", "key", "value", "output"] {
                t.push((format!("temporal.{p}.weight"), vec![d, d]));
            }
            t.push(("temporal.lag".into(), vec![self.window, d]));
            t.push(("readout.object_score.weight".into(), vec![1, d]));
            for i in 0..self.readout_layers {
                let input = if i == 0 {
                    self.graph_readout()
                } else {
                    self.decoder_hidden
                };
                t.push((
                    format!("readout.mlp.{i}.weight"),
                    vec![self.decoder_hidden, input],
                ));
                t.push((format!("readout.mlp.{i}.bias"), vec![self.decoder_hidden]));
            }
        }
        let (r, h, a) = (self.readout(), self.decoder_hidden, self.action_len());
        if self.bernoulli_gripper {
            t.push(("gripper.weight".into(), vec![self.gripper_logits(), r]));
            t.push(("gripper.bias".into(), vec![self.gripper_logits()]));
        }
        t.push(("decoder.hidden.weight".into(), vec![h, r]));
        t.push(("decoder.hidden.bias".into(), vec![h]));
        t.push(("decoder.output.weight".into(), vec![self.decoder_out(), h]));
        t.push(("decoder.output.bias".into(), vec![self.decoder_out()]));
        t.push(("refine.hidden.weight".into(), vec![h, r + a]));
        t.push(("refine.hidden.bias".into(), vec![h]));
        t.push(("refine.output.weight".into(), vec![a, h]));
        t.push(("refine.output.bias".into(), vec![a]));
        for (group, n) in [
            ("joint", JOINT_FEATURES),
            ("object", OBJECT_FEATURES),
            ("action", ACTION_DIMS),
        ] {
            t.push((format!("norm.{group}.mean"), vec![n]));
            t.push((format!("norm.{group}.std"), vec![n]));
        }
        t
    }

    fn metadata(&self) -> HashMap<String, String> {
        let mut m = HashMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(format!("dgv.{k}"), v);
        };
        put("feature_spec", FEATURE_SPEC_VERSION.to_string());
        put("architecture", self.architecture.as_str().to_string());
        put("hidden", self.hidden.to_string());
        put("layers", self.layers.to_string());
        put("window", self.window.to_string());
        put("modes", self.modes.to_string());
        put("horizon", self.horizon.to_string());
        put("decoder_hidden", self.decoder_hidden.to_string());
        put("temporal", self.temporal.to_string());
        put("local_update", self.local_update.to_string());
        put("joint_object_edges", self.joint_object_edges.to_string());
        put("joint_velocity", self.joint_velocity.to_string());
        put("grasp_offset", self.grasp_offset.to_string());
        put("hand_geometry", self.hand_geometry.to_string());
        let gripper = if self.bernoulli_gripper {
            "bernoulli"
        } else {
            "gmm"
        };
        put("gripper", gripper.to_string());
        put("readout_layers", self.readout_layers.to_string());
        put("object_slots", self.object_slots.to_string());
        m
    }

    fn from_metadata(m: &HashMap<String, String>) -> Result<Self, ModelError> {
        let get = |k: &str| {
            m.get(&format!("dgv.{k}")).ok_or_else(|| ModelError::Metadata {
                key: format!("dgv.{k}"),
                problem: "is missing".into(),
            })
        };
        let number = |k: &str, lo: usize, hi: usize| -> Result<usize, ModelError> {
            let v: usize = get(k)?.parse().map_err(|_| ModelError::Metadata {
                key: format!("dgv.{k}"),
                problem: "is not an integer".into(),
            })?;
            if (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(ModelError::Metadata {
                    key: format!("dgv.{k}"),
                    problem: format!("= {v} is out of range {lo}..={hi}"),
                })
            }
        };
        let flag = |k: &str| -> Result<bool, ModelError> {
            get(k)?.parse().map_err(|_| ModelError::Metadata {
                key: format!("dgv.{k}"),
                problem: "must be true or false".into(),
            })
        };
        let spec = number("feature_spec", 0, u32::MAX as usize)?;
        if spec != FEATURE_SPEC_VERSION as usize {
            return Err(ModelError::Metadata {
                key: "dgv.feature_spec".into(),
                problem: format!("= {spec}, this build reads feature spec {FEATURE_SPEC_VERSION}"),
            });
        }
        let architecture = match get("architecture")?.as_str() {
            "dgv" => Architecture::Dgv,
            "mlp_bc" => Architecture::MlpBc,
            other => {
                return Err(ModelError::Metadata {
                    key: "dgv.architecture".into(),
                    problem: format!("= `{other}` is unknown: allowed dgv, mlp_bc"),
                })
            }
        };
        Ok(Self {
            architecture,
            hidden: number("hidden", 1, 1024)?,
            layers: number("layers", 1, 8)?,
            window: number("window", 1, 64)?,
            modes: number("modes", 1, 64)?,
            horizon: number("horizon", 1, 64)?,
            decoder_hidden: number("decoder_hidden", 1, 4096)?,
            temporal: flag("temporal")?,
            local_update: flag("local_update")?,
            joint_object_edges: flag("joint_object_edges")?,
            joint_velocity: match m.get("dgv.joint_velocity") {
                None => true,
                Some(_) => flag("joint_velocity")?,
            },
            grasp_offset: match m.get("dgv.grasp_offset") {
                None => false,
                Some(_) => flag("grasp_offset")?,
            },
            hand_geometry: match m.get("dgv.hand_geometry") {
                None => false,
                Some(_) => flag("hand_geometry")?,
            },
            bernoulli_gripper: match m.get("dgv.gripper").map(String::as_str) {
                None | Some("gmm") => false,
                Some("bernoulli") => true,
                Some(other) => {
                    return Err(ModelError::Metadata {
                        key: "dgv.gripper".into(),
                        problem: format!("= `{other}` is unknown: allowed gmm, bernoulli"),
                    })
                }
            },
            readout_layers: match (m.get("dgv.readout_layers"), architecture) {
                (None, _) => 0,
                (Some(_), Architecture::Dgv) => number("readout_layers", 0, MAX_READOUT_LAYERS)?,
                (Some(_), Architecture::MlpBc) => number("readout_layers", 0, 0)?,
            },
            object_slots: match (m.get("dgv.object_slots"), architecture) {
                (None, _) => false,
                (Some(_), Architecture::Dgv) => flag("object_slots")?,
                (Some(v), Architecture::MlpBc) if v == "false" => false,
                (Some(_), Architecture::MlpBc) => {
                    return Err(ModelError::Metadata {
                        key: "dgv.object_slots".into(),
                        problem: "must be false for architecture mlp_bc".into(),
                    })
                }
            },
        })
    }
}

/// A model file that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    /// Unreadable file.
    Read(String),
    /// Not a safetensors file.
    Format(String),
    /// A metadata key missing or out of range.
    Metadata {
        /// The key.
        key: String,
        /// What is wrong.
        problem: String,
    },
    /// A tensor missing, of the wrong shape or dtype, or unexpected.
    Tensor {
        /// The tensor.
        name: String,
        /// What is wrong.
        problem: String,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::Read(e) => write!(f, "model file cannot be read: {e}"),
            ModelError::Format(e) => write!(f, "model file is not a valid safetensors file: {e}"),
            ModelError::Metadata { key, problem } => write!(f, "model metadata `{key}` {problem}"),
            ModelError::Tensor { name, problem } => write!(f, "model tensor `{name}` {problem}"),
        }
    }
}

impl std::error::Error for ModelError {}

/// The weights of one model, by name.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelWeights {
    /// Dimensions and variant.
    pub spec: ModelSpec,
    tensors: BTreeMap<String, Vec<f32>>,
}

impl ModelWeights {
    /// Random weights (fan-in scaled, deterministic in `seed`), identity normalization.
    pub fn random(spec: ModelSpec, seed: u64) -> Self {
        let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut next = move || {
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            ((state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        let mut tensors = BTreeMap::new();
        for (name, shape) in spec.tensor_shapes() {
            let n: usize = shape.iter().product();
            let values = if name.ends_with(".std") {
                vec![1.0; n]
            } else if name.ends_with(".mean") {
                vec![0.0; n]
            } else {
                let fan_in = *shape.last().expect("shape") as f32;
                let scale = if shape.len() == 2 {
                    (1.0 / fan_in).sqrt()
                } else {
                    0.1
                };
                (0..n).map(|_| next() * scale).collect()
            };
            tensors.insert(name, values);
        }
        Self { spec, tensors }
    }

    /// Values of tensor `name` (it exists: every name of the spec is present).
    pub fn get(&self, name: &str) -> &[f32] {
        self.tensors
            .get(name)
            .unwrap_or_else(|| panic!("tensor {name} in spec"))
    }

    /// Mutable values of tensor `name`.
    pub fn get_mut(&mut self, name: &str) -> &mut [f32] {
        self.tensors
            .get_mut(name)
            .unwrap_or_else(|| panic!("tensor {name} in spec"))
    }

    /// Serializes to safetensors bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let shapes: HashMap<String, Vec<usize>> = self.spec.tensor_shapes().into_iter().collect();
        let bytes: Vec<(String, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(n, v)| (n.clone(), v.iter().flat_map(|x| x.to_le_bytes()).collect()))
            .collect();
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
            .iter()
            .map(|(n, b)| {
                (
                    n.clone(),
                    safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shapes[n].clone(), b)
                        .expect("consistent view"),
                )
            })
            .collect();
        safetensors::serialize(views, Some(self.spec.metadata())).expect("serializable tensors")
    }

    /// Writes a safetensors file.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_bytes())
    }

    /// Reads and checks a safetensors file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let bytes = std::fs::read(path).map_err(|e| ModelError::Read(format!("{}: {e}", path.display())))?;
        Self::from_bytes(&bytes)
    }

    /// Parses and checks safetensors bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelError> {
        let (_, metadata) =
            safetensors::SafeTensors::read_metadata(bytes).map_err(|e| ModelError::Format(e.to_string()))?;
        let spec =
            ModelSpec::from_metadata(metadata.metadata().as_ref().ok_or_else(|| ModelError::Metadata {
                key: "dgv.*".into(),
                problem: "is missing (no metadata)".into(),
            })?)?;
        let file =
            safetensors::SafeTensors::deserialize(bytes).map_err(|e| ModelError::Format(e.to_string()))?;
        let expected = spec.tensor_shapes();
        for name in file.names() {
            if !expected.iter().any(|(n, _)| n == name) {
                return Err(ModelError::Tensor {
                    name: name.to_owned(),
                    problem: "is not part of this model spec".into(),
                });
            }
        }
        let mut tensors = BTreeMap::new();
        for (name, shape) in expected {
            let view = file.tensor(&name).map_err(|_| ModelError::Tensor {
                name: name.clone(),
                problem: "is missing".into(),
            })?;
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(ModelError::Tensor {
                    name,
                    problem: format!("has dtype {:?}, expected F32", view.dtype()),
                });
            }
            if view.shape() != shape.as_slice() {
                return Err(ModelError::Tensor {
                    name,
                    problem: format!("has shape {:?}, expected {shape:?}", view.shape()),
                });
            }
            let values: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if values.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::Tensor {
                    name,
                    problem: "contains NaN or infinity".into(),
                });
            }
            if name.ends_with(".std") && values.iter().any(|&v| v <= 0.0) {
                return Err(ModelError::Tensor {
                    name,
                    problem: "must be positive (a normalization std)".into(),
                });
            }
            tensors.insert(name, values);
        }
        Ok(Self { spec, tensors })
    }
}
