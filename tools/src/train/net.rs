//! The DGV network in candle, for training: the same computation as the daemon's
//! allocation-free [`DgvNetwork`](dgv_core::dgv::network::DgvNetwork), written with
//! differentiable tensor ops and batched over whole episodes.
//!
//! Batching follows the runtime's caching: the spatial part (encoders, GAT fusion of the
//! perturbed objects, typed GCN) is causal and per step, so it runs **once per step of an
//! episode** — every step of every episode in the batch is one disjoint graph. The temporal
//! attention of a node at step t reads the keys of the same node at steps t−W+1…t: a banded
//! causal window, gathered with one index per (node, lag) and masked where the node did not
//! exist. Every step of the episode is a training sample, so nothing is encoded twice.
//!
//! Only ops with a backward pass are used (`index_select`, `index_add`, the composed
//! `candle_nn::ops::softmax`); group maxima for the segment softmaxes are constants (a softmax
//! does not change when a constant is subtracted), computed from the values.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Result, Tensor, Var, D};
use dgv_core::dgv::graph::{
    GraphStep, EDGE_KINDS, HAND_GEOMETRY_DIMS, JOINT_FEATURES, JOINT_NODES, JOINT_NODES_PER_ARM,
    OBJECT_FEATURES,
};
use dgv_core::dgv::model::{Architecture, ModelSpec, ModelWeights, ACTION_DIMS, PROPRIO_DIMS};
use dgv_core::dgv::network::{mlp_input, GAT_NEGATIVE_SLOPE};
use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};

use crate::dataset::Episode;

/// Feature and action normalization (mean, std), stored in the model file.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalization {
    /// Joint features (12).
    pub joint: (Vec<f32>, Vec<f32>),
    /// Object features (24).
    pub object: (Vec<f32>, Vec<f32>),
    /// Action dimensions (16).
    pub action: (Vec<f32>, Vec<f32>),
}

/// Floor under a standard deviation (a constant feature keeps scale 1).
const MIN_STD: f64 = 1e-6;

fn mean_std(sums: &[f64], squares: &[f64], n: f64) -> (Vec<f32>, Vec<f32>) {
    let mean: Vec<f64> = sums.iter().map(|s| s / n.max(1.0)).collect();
    let std = squares
        .iter()
        .zip(&mean)
        .map(|(q, m)| {
            let var = (q / n.max(1.0) - m * m).max(0.0);
            if var.sqrt() < MIN_STD {
                1.0
            } else {
                var.sqrt() as f32
            }
        })
        .collect();
    (mean.iter().map(|&m| m as f32).collect(), std)
}

impl Normalization {
    /// Statistics over every node and every label of `episodes`.
    pub fn fit(episodes: &[&Episode], horizon: usize) -> Self {
        let mut js = [vec![0.0f64; JOINT_FEATURES], vec![0.0f64; JOINT_FEATURES]];
        let mut os = [vec![0.0f64; OBJECT_FEATURES], vec![0.0f64; OBJECT_FEATURES]];
        let mut acts = [vec![0.0f64; ACTION_DIMS], vec![0.0f64; ACTION_DIMS]];
        let (mut nj, mut no, mut na) = (0.0, 0.0, 0.0);
        let mut label = vec![0.0f32; horizon * ACTION_DIMS];
        for e in episodes {
            for (t, step) in e.steps.iter().enumerate() {
                for (i, &x) in step.joint_features.iter().enumerate() {
                    js[0][i % JOINT_FEATURES] += x as f64;
                    js[1][i % JOINT_FEATURES] += (x as f64).powi(2);
                }
                nj += JOINT_NODES as f64;
                for (i, &x) in step.object_features[..step.object_count * OBJECT_FEATURES]
                    .iter()
                    .enumerate()
                {
                    os[0][i % OBJECT_FEATURES] += x as f64;
                    os[1][i % OBJECT_FEATURES] += (x as f64).powi(2);
                }
                no += step.object_count as f64;
                e.label(t, horizon, &mut label);
                for (i, &x) in label.iter().enumerate() {
                    acts[0][i % ACTION_DIMS] += x as f64;
                    acts[1][i % ACTION_DIMS] += (x as f64).powi(2);
                }
                na += horizon as f64;
            }
        }
        Self {
            joint: mean_std(&js[0], &js[1], nj),
            object: mean_std(&os[0], &os[1], no),
            action: mean_std(&acts[0], &acts[1], na),
        }
    }

    /// The statistics stored in `weights`.
    pub fn from_weights(weights: &ModelWeights) -> Self {
        let pair = |g: &str| {
            (
                weights.get(&format!("norm.{g}.mean")).to_vec(),
                weights.get(&format!("norm.{g}.std")).to_vec(),
            )
        };
        Self {
            joint: pair("joint"),
            object: pair("object"),
            action: pair("action"),
        }
    }

    /// Writes the statistics into `weights`.
    pub fn store(&self, weights: &mut ModelWeights) {
        for (group, (m, s)) in [
            ("joint", &self.joint),
            ("object", &self.object),
            ("action", &self.action),
        ] {
            weights.get_mut(&format!("norm.{group}.mean")).copy_from_slice(m);
            weights.get_mut(&format!("norm.{group}.std")).copy_from_slice(s);
        }
    }
}

/// A batch of whole episodes, as index tensors over one disjoint graph.
pub struct Batch {
    /// Steps (= samples) S.
    pub samples: usize,
    nodes: usize,
    joint_x: Tensor,
    object_x: Tensor,
    object_count: usize,
    // GAT: one group per perturbed object, members {v} ∪ N(v).
    gat_groups: usize,
    gat_member: Tensor,
    gat_group: Tensor,
    gat_group_ids: Vec<u32>,
    gat_first: Tensor,
    gat_node: Tensor,
    // GCN: messages gathered from the stacked per-kind projections.
    edge_source: Tensor,
    edge_destination: Tensor,
    edge_scale: Tensor,
    // Temporal: key row per (node, lag) and an additive mask.
    key_index: Tensor,
    key_mask: Tensor,
    // Readout.
    object_step: Tensor,
    object_step_ids: Vec<u32>,
    proprio: Tensor,
    /// Each sample's hand geometry `[S, HAND_GEOMETRY_DIMS]`.
    hand_geometry: Tensor,
    /// Per sample and arm, the node row of its nearest graspable object (`nodes`: none, a
    /// zero row), `[S·2]`.
    hand_object_rows: Tensor,
    /// MLP-BC's flattened input `[S, in]` (built by the runtime's own function).
    flat_x: Option<Tensor>,
    /// Normalized chunk labels `[S, H·16]`.
    pub targets: Tensor,
    /// The labels' gripper commands in [0, 1], `[S, H·2]` (the Bernoulli head's targets).
    pub gripper_targets: Tensor,
}

/// Mask value for a lag where the node did not exist.
const MASKED: f32 = -1e9;

impl Batch {
    /// Perturbed objects in the batch (GAT local updates).
    pub fn perturbed_objects(&self) -> usize {
        self.gat_groups
    }

    /// Builds the batch of `episodes` for `spec`, normalized with `norm`.
    pub fn new(
        episodes: &[&Episode],
        spec: &ModelSpec,
        norm: &Normalization,
        dtype: DType,
        device: &Device,
    ) -> Result<Self> {
        let steps: Vec<&GraphStep> = episodes.iter().flat_map(|e| e.steps.iter()).collect();
        let s = steps.len();
        let objects: usize = steps.iter().map(|st| st.object_count).sum();
        let n = s * JOINT_NODES + objects;
        // Global node index of (step, local node).
        let mut object_offset = Vec::with_capacity(s);
        let mut acc = s * JOINT_NODES;
        for st in &steps {
            object_offset.push(acc);
            acc += st.object_count;
        }
        let global = |t: usize, local: usize| -> usize {
            if local < JOINT_NODES {
                t * JOINT_NODES + local
            } else {
                object_offset[t] + local - JOINT_NODES
            }
        };

        let mut joint_x = Vec::with_capacity(s * JOINT_NODES * JOINT_FEATURES);
        let mut object_x = Vec::with_capacity(objects * OBJECT_FEATURES);
        let mut object_step = Vec::with_capacity(objects);
        for (t, st) in steps.iter().enumerate() {
            for (i, &y) in st.joint_features.iter().enumerate() {
                let f = i % JOINT_FEATURES;
                joint_x.push((y - norm.joint.0[f]) / norm.joint.1[f]);
            }
            for (i, &y) in st.object_features[..st.object_count * OBJECT_FEATURES]
                .iter()
                .enumerate()
            {
                let f = i % OBJECT_FEATURES;
                object_x.push((y - norm.object.0[f]) / norm.object.1[f]);
            }
            object_step.extend(std::iter::repeat_n(t as u32, st.object_count));
        }

        let (mut gat_member, mut gat_group, mut gat_first, mut gat_node) = (vec![], vec![], vec![], vec![]);
        let (mut src, mut dst, mut scale) = (vec![], vec![], vec![]);
        let mut degree = vec![0.0f32; EDGE_KINDS * (JOINT_NODES + 64)];
        for (t, st) in steps.iter().enumerate() {
            let local_n = st.node_count();
            for o in 0..st.object_count {
                if !st.perturbed[o] {
                    continue;
                }
                let v = JOINT_NODES + o;
                let g = gat_node.len() as u32;
                gat_first.push(gat_member.len() as u32);
                gat_node.push(global(t, v) as u32);
                gat_member.push(global(t, v) as u32);
                gat_group.push(g);
                for e in st.edges.iter().filter(|e| e.dst as usize == v) {
                    gat_member.push(global(t, e.src as usize) as u32);
                    gat_group.push(g);
                }
            }
            if degree.len() < EDGE_KINDS * local_n {
                degree.resize(EDGE_KINDS * local_n, 0.0);
            }
            degree[..EDGE_KINDS * local_n].fill(0.0);
            for e in &st.edges {
                degree[e.kind as usize * local_n + e.dst as usize] += e.weight;
            }
            for e in &st.edges {
                let k = e.kind as usize;
                src.push((k * n + global(t, e.src as usize)) as u32);
                dst.push(global(t, e.dst as usize) as u32);
                scale.push(e.weight / degree[k * local_n + e.dst as usize]);
            }
        }

        // Temporal band: episode boundaries cut the window (the daemon starts a task with an
        // empty window).
        let w = spec.window;
        let mut key_index = vec![0u32; n * w];
        let mut key_mask = vec![MASKED; n * w];
        let mut first = 0;
        for e in episodes {
            for t in 0..e.len() {
                let gt = first + t;
                let st = steps[gt];
                for i in 0..st.node_count() {
                    let row = global(gt, i);
                    let mut slot = 0;
                    for lag in 0..w.min(t + 1) {
                        let past = steps[gt - lag];
                        let index = if i < JOINT_NODES {
                            Some(i)
                        } else {
                            past.find_object(st.object_ids[i - JOINT_NODES])
                                .map(|o| JOINT_NODES + o)
                        };
                        if let Some(index) = index {
                            key_index[row * w + slot] = (lag * n + global(gt - lag, index)) as u32;
                            key_mask[row * w + slot] = 0.0;
                            slot += 1;
                        }
                    }
                }
            }
            first += e.len();
        }

        let h = spec.horizon;
        let hand_geometry: Vec<f32> = steps.iter().flat_map(|st| st.hand_geometry).collect();
        let hand_object_rows: Vec<u32> = steps
            .iter()
            .enumerate()
            .flat_map(|(t, st)| {
                st.hand_objects
                    .map(|o| o.map_or(n, |o| global(t, JOINT_NODES + o)) as u32)
            })
            .collect();
        let mut proprio = Vec::with_capacity(s * PROPRIO_DIMS);
        let mut targets = Vec::with_capacity(s * h * ACTION_DIMS);
        let mut gripper_targets = Vec::with_capacity(s * h * ARM_COUNT);
        let mut label = vec![0.0f32; h * ACTION_DIMS];
        for e in episodes {
            for t in 0..e.len() {
                proprio.extend_from_slice(&e.proprio[t]);
                e.label(t, h, &mut label);
                for (i, y) in label.iter().enumerate() {
                    let dim = i % ACTION_DIMS;
                    targets.push((y - norm.action.0[dim]) / norm.action.1[dim]);
                    if dim >= JOINT_COUNT {
                        gripper_targets.push(y.clamp(0.0, 1.0));
                    }
                }
            }
        }

        let f = |v: Vec<f32>, shape: &[usize]| Tensor::from_vec(v, shape, device)?.to_dtype(dtype);
        let flat_x = if spec.architecture == Architecture::MlpBc {
            let width = spec.mlp_input();
            let mut x = vec![0.0f32; s * width];
            let mut t = 0;
            for e in episodes {
                for (step, proprio) in e.steps.iter().zip(&e.proprio) {
                    mlp_input(
                        step,
                        &norm.joint,
                        &norm.object,
                        proprio,
                        &mut x[t * width..(t + 1) * width],
                    );
                    t += 1;
                }
            }
            Some(f(x, &[s, width])?)
        } else {
            None
        };
        let u = |v: Vec<u32>| {
            let len = v.len();
            Tensor::from_vec(v, len, device)
        };
        let edges = scale.len();
        let groups = gat_node.len();
        Ok(Self {
            samples: s,
            nodes: n,
            joint_x: f(joint_x, &[s * JOINT_NODES, JOINT_FEATURES])?,
            object_x: f(object_x, &[objects, OBJECT_FEATURES])?,
            object_count: objects,
            gat_groups: groups,
            gat_member: u(gat_member)?,
            gat_group_ids: gat_group.clone(),
            gat_group: u(gat_group)?,
            gat_first: u(gat_first)?,
            gat_node: u(gat_node)?,
            edge_source: u(src)?,
            edge_destination: u(dst)?,
            edge_scale: f(scale, &[edges, 1])?,
            key_index: u(key_index)?,
            key_mask: f(key_mask, &[n, w])?,
            object_step_ids: object_step.clone(),
            object_step: u(object_step)?,
            proprio: f(proprio, &[s, PROPRIO_DIMS])?,
            hand_geometry: f(hand_geometry, &[s, HAND_GEOMETRY_DIMS])?,
            hand_object_rows: u(hand_object_rows)?,
            targets: f(targets, &[s, h * ACTION_DIMS])?,
            gripper_targets: f(gripper_targets, &[s, h * ARM_COUNT])?,
            flat_x,
        })
    }
}

/// The trainable parameters, named as in the model file.
pub struct TrainNet {
    /// The model's dimensions and variant.
    pub spec: ModelSpec,
    /// Every trained tensor (the `norm.*` statistics are not trained).
    pub vars: BTreeMap<String, Var>,
    dtype: DType,
    device: Device,
}

/// What the network computes for a batch.
pub struct Forward {
    /// Mixture logits `[S, M]`.
    pub logits: Tensor,
    /// Mode means `[S, M, A]` (normalized).
    pub means: Tensor,
    /// Mode log standard deviations `[S, M, A]`.
    pub log_std: Tensor,
    /// The most likely mode of each sample.
    pub mode: Vec<u32>,
    /// Refined ΔΠ of the most likely mode `[S, A]` (normalized).
    pub refined: Tensor,
    /// The Bernoulli gripper head's logits `[S, H·2]` (models trained with it).
    pub gripper_logits: Option<Tensor>,
}

/// Bound on |log σ| of the mixture components (a smooth squash, only the trainer uses σ).
pub const LOG_STD_BOUND: f64 = 5.0;

/// Per-group maxima of `values` (a constant: subtracting it does not change a softmax).
fn group_max(values: &Tensor, groups: &[u32], count: usize) -> Result<Tensor> {
    let v: Vec<f32> = values.to_dtype(DType::F32)?.to_vec1()?;
    let mut max = vec![f32::NEG_INFINITY; count];
    for (x, &g) in v.iter().zip(groups) {
        max[g as usize] = max[g as usize].max(*x);
    }
    for m in &mut max {
        if !m.is_finite() {
            *m = 0.0;
        }
    }
    Tensor::from_vec(max, count, values.device())?.to_dtype(values.dtype())
}

/// Softmax of `values` within groups (`group` as tensor and as ids).
fn segment_softmax(values: &Tensor, group: &Tensor, ids: &[u32], count: usize) -> Result<Tensor> {
    let max = group_max(values, ids, count)?;
    let ex = (values - max.index_select(group, 0)?)?.exp()?;
    let zeros = Tensor::zeros(count, values.dtype(), values.device())?;
    let sums = zeros.index_add(group, &ex, 0)?;
    ex / sums.index_select(group, 0)?
}

fn linear(x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> Result<Tensor> {
    let y = x.matmul(&w.t()?)?;
    match b {
        Some(b) => y.broadcast_add(b),
        None => Ok(y),
    }
}

impl TrainNet {
    /// Trainable copies of `weights` (all but the normalization).
    pub fn new(weights: &ModelWeights, dtype: DType, device: &Device) -> Result<Self> {
        let mut vars = BTreeMap::new();
        for (name, shape) in weights.spec.tensor_shapes() {
            if name.starts_with("norm.") {
                continue;
            }
            let t = Tensor::from_vec(weights.get(&name).to_vec(), shape, device)?.to_dtype(dtype)?;
            vars.insert(name, Var::from_tensor(&t)?);
        }
        Ok(Self {
            spec: weights.spec,
            vars,
            dtype,
            device: device.clone(),
        })
    }

    /// The parameters as a list (for the optimizer).
    pub fn all_vars(&self) -> Vec<Var> {
        self.vars.values().cloned().collect()
    }

    fn p(&self, name: &str) -> &Tensor {
        self.vars
            .get(name)
            .unwrap_or_else(|| panic!("parameter {name}"))
            .as_tensor()
    }

    /// Copies the trained values into `weights` (same spec).
    pub fn store(&self, weights: &mut ModelWeights) -> Result<()> {
        for (name, var) in &self.vars {
            let v: Vec<f32> = var.as_tensor().to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
            weights.get_mut(name).copy_from_slice(&v);
        }
        Ok(())
    }

    /// The forward pass over a batch.
    pub fn forward(&self, b: &Batch) -> Result<Forward> {
        let readout = match self.spec.architecture {
            Architecture::Dgv => self.graph_readout(b)?,
            Architecture::MlpBc => {
                let x = b
                    .flat_x
                    .as_ref()
                    .expect("an MLP-BC batch has the flattened input");
                let h = linear(x, self.p("mlp.input.weight"), Some(self.p("mlp.input.bias")))?.relu()?;
                linear(&h, self.p("mlp.hidden.weight"), Some(self.p("mlp.hidden.bias")))?.relu()?
            }
        };
        self.head(&readout, b.samples)
    }

    /// Encoders → GAT → GCN → temporal attention → readout (`[S, spec.readout()]`).
    fn graph_readout(&self, b: &Batch) -> Result<Tensor> {
        let spec = &self.spec;
        let (d, n, s) = (spec.hidden, b.nodes, b.samples);
        let zeros = |rows: usize| Tensor::zeros((rows, d), self.dtype, &self.device);

        // Encoders.
        let hj = linear(
            &b.joint_x,
            self.p("encoder.joint.weight"),
            Some(self.p("encoder.joint.bias")),
        )?;
        let mut h = if b.object_count > 0 {
            let ho = linear(
                &b.object_x,
                self.p("encoder.object.weight"),
                Some(self.p("encoder.object.bias")),
            )?;
            Tensor::cat(&[&hj, &ho], 0)?
        } else {
            hj
        }
        .relu()?;

        // GAT local update of the perturbed objects, from the un-fused embeddings.
        if b.gat_groups > 0 {
            let wh = linear(&h.index_select(&b.gat_member, 0)?, self.p("gat.weight"), None)?;
            let a = self.p("gat.attention");
            let a_query = a.narrow(0, 0, d)?.reshape((d, 1))?;
            let a_key = a.narrow(0, d, d)?.reshape((d, 1))?;
            let query = wh.index_select(&b.gat_first, 0)?.matmul(&a_query)?.squeeze(1)?;
            let key = wh.matmul(&a_key)?.squeeze(1)?;
            let e = (query.index_select(&b.gat_group, 0)? + key)?;
            let e = e.maximum(&(&e * GAT_NEGATIVE_SLOPE as f64)?)?;
            let alpha = segment_softmax(&e, &b.gat_group, &b.gat_group_ids, b.gat_groups)?;
            let fused =
                zeros(b.gat_groups)?.index_add(&b.gat_group, &wh.broadcast_mul(&alpha.unsqueeze(1)?)?, 0)?;
            h = (&h + zeros(n)?.index_add(&b.gat_node, &fused.elu(1.0)?, 0)?)?;
        }

        // Typed spatial GCN: h ← h + ReLU(W_self h + b + Σ_k mean_w W_k h_src).
        let kinds = [
            "joint_joint",
            "object_to_joint",
            "joint_to_object",
            "object_object",
        ];
        for l in 0..spec.layers {
            let own = linear(
                &h,
                self.p(&format!("gcn.{l}.self.weight")),
                Some(self.p(&format!("gcn.{l}.bias"))),
            )?;
            let projected: Vec<Tensor> = kinds
                .iter()
                .map(|k| linear(&h, self.p(&format!("gcn.{l}.{k}.weight")), None))
                .collect::<Result<_>>()?;
            let stacked = Tensor::cat(&projected, 0)?;
            let messages = stacked
                .index_select(&b.edge_source, 0)?
                .broadcast_mul(&b.edge_scale)?;
            let next = (own + zeros(n)?.index_add(&b.edge_destination, &messages, 0)?)?;
            h = (&h + next.relu()?)?;
        }

        // Temporal self-attention over the banded causal window.
        let attended = if spec.temporal {
            let w = spec.window;
            let lag = self.p("temporal.lag");
            let q = linear(&h, self.p("temporal.query.weight"), None)?;
            let stack_lags = |proj: &Tensor, lag_proj: &Tensor| -> Result<Tensor> {
                // Row lag·N + node: the node's projection plus the lag's.
                let rows: Vec<Tensor> = (0..w)
                    .map(|l| proj.broadcast_add(&lag_proj.narrow(0, l, 1)?))
                    .collect::<Result<_>>()?;
                Tensor::cat(&rows, 0)?
                    .index_select(&b.key_index, 0)?
                    .reshape((n, w, d))
            };
            let k = linear(&h, self.p("temporal.key.weight"), None)?;
            let v = linear(&h, self.p("temporal.value.weight"), None)?;
            let lag_k = linear(lag, self.p("temporal.key.weight"), None)?;
            let lag_v = linear(lag, self.p("temporal.value.weight"), None)?;
            let keys = stack_lags(&k, &lag_k)?;
            let values = stack_lags(&v, &lag_v)?;
            let scores = (keys.broadcast_mul(&q.unsqueeze(1)?)?.sum(D::Minus1)? * (1.0 / (d as f64).sqrt()))?;
            let alpha = candle_nn::ops::softmax(&(scores + &b.key_mask)?, D::Minus1)?;
            let context = values.broadcast_mul(&alpha.unsqueeze(2)?)?.sum(1)?;
            (linear(&context, self.p("temporal.output.weight"), None)? + &h)?
        } else {
            h
        };

        // Readout: arm means, attention-pooled objects, proprioception.
        let joints = attended
            .narrow(0, 0, s * JOINT_NODES)?
            .reshape((s, 2, JOINT_NODES_PER_ARM, d))?;
        let arms = joints.mean(2)?.reshape((s, 2 * d))?;
        let pooled = if b.object_count > 0 {
            let z = attended.narrow(0, s * JOINT_NODES, b.object_count)?;
            let score = z
                .matmul(&self.p("readout.object_score.weight").t()?)?
                .squeeze(1)?;
            let alpha = segment_softmax(&score, &b.object_step, &b.object_step_ids, s)?;
            zeros(s)?.index_add(&b.object_step, &z.broadcast_mul(&alpha.unsqueeze(1)?)?, 0)?
        } else {
            zeros(s)?
        };
        let mut readout = if spec.hand_geometry {
            // Each arm's grasp node in its own slot, then the hands' geometry.
            let grasp = joints
                .narrow(2, JOINT_NODES_PER_ARM - 1, 1)?
                .reshape((s, 2 * d))?;
            Tensor::cat(&[&arms, &pooled, &b.proprio, &grasp, &b.hand_geometry], 1)?
        } else {
            Tensor::cat(&[&arms, &pooled, &b.proprio], 1)?
        };
        if spec.object_slots {
            // Each arm's nearest graspable object in its own slot (a zero row: none).
            let padded = Tensor::cat(&[&attended, &zeros(1)?], 0)?;
            let slots = padded.index_select(&b.hand_object_rows, 0)?.reshape((s, 2 * d))?;
            readout = Tensor::cat(&[&readout, &slots], 1)?;
        }
        for i in 0..spec.readout_layers {
            readout = linear(
                &readout,
                self.p(&format!("readout.mlp.{i}.weight")),
                Some(self.p(&format!("readout.mlp.{i}.bias"))),
            )?
            .relu()?;
        }
        Ok(readout)
    }

    /// GMM decoder and refinement of the most likely mode.
    fn head(&self, readout: &Tensor, s: usize) -> Result<Forward> {
        let spec = &self.spec;
        // GMM decoder.
        let (m, a) = (spec.modes, spec.action_len());
        let hidden = linear(
            readout,
            self.p("decoder.hidden.weight"),
            Some(self.p("decoder.hidden.bias")),
        )?
        .relu()?;
        let out = linear(
            &hidden,
            self.p("decoder.output.weight"),
            Some(self.p("decoder.output.bias")),
        )?;
        let logits = out.narrow(1, 0, m)?;
        let means = out.narrow(1, m, m * a)?.reshape((s, m, a))?;
        let raw_log_std = out.narrow(1, m + m * a, m * a)?.reshape((s, m, a))?;
        let log_std = ((raw_log_std / LOG_STD_BOUND)?.tanh()? * LOG_STD_BOUND)?;

        // Refinement of the most likely mode's mean (what the daemon executes).
        let logit_values: Vec<f32> = logits.to_dtype(DType::F32)?.flatten_all()?.to_vec1()?;
        let mode: Vec<u32> = (0..s)
            .map(|i| {
                let row = &logit_values[i * m..(i + 1) * m];
                (0..m).max_by(|&x, &y| row[x].total_cmp(&row[y])).unwrap_or(0) as u32
            })
            .collect();
        let pick: Vec<u32> = mode
            .iter()
            .enumerate()
            .map(|(i, &k)| i as u32 * m as u32 + k)
            .collect();
        let pick = Tensor::from_vec(pick, s, &self.device)?;
        let mean = means.reshape((s * m, a))?.index_select(&pick, 0)?;
        let refine_in = Tensor::cat(&[readout, &mean], 1)?;
        let refine_hidden = linear(
            &refine_in,
            self.p("refine.hidden.weight"),
            Some(self.p("refine.hidden.bias")),
        )?
        .relu()?;
        let refined = (mean
            + linear(
                &refine_hidden,
                self.p("refine.output.weight"),
                Some(self.p("refine.output.bias")),
            )?)?;
        let gripper_logits = if spec.bernoulli_gripper {
            Some(linear(
                readout,
                self.p("gripper.weight"),
                Some(self.p("gripper.bias")),
            )?)
        } else {
            None
        };
        Ok(Forward {
            logits,
            means,
            log_std,
            mode,
            refined,
            gripper_logits,
        })
    }
}

/// Weights of the training objective.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossWeights {
    /// L2 between the refined chunk and the label.
    pub refine: f64,
    /// L2 on successive increments of the refined chunk (the paper's smoothness penalty).
    pub smoothness: f64,
}

/// The terms of the objective, as tensors (scalar each).
pub struct Loss {
    /// GMM negative log-likelihood per action dimension (mean over samples).
    pub nll: Tensor,
    /// Refinement L2.
    pub refine: Tensor,
    /// Smoothness L2.
    pub smoothness: Tensor,
    /// Binary cross-entropy of the Bernoulli gripper head (0 without one).
    pub gripper: Tensor,
    /// `nll + w_refine · refine + w_smooth · smoothness + gripper`.
    pub total: Tensor,
}

/// The objective of paper §4.4 for `forward` against the labels of `batch`, plus the
/// Bernoulli gripper head's cross-entropy where the model has one.
pub fn loss(forward: &Forward, batch: &Batch, horizon: usize, weights: LossWeights) -> Result<Loss> {
    let targets = &batch.targets;
    let (s, _, a) = forward.means.dims3()?;
    let y = targets.unsqueeze(1)?;
    let z = (y.broadcast_sub(&forward.means)? / forward.log_std.exp()?)?;
    let log_normal = ((z.sqr()? * -0.5)? - &forward.log_std)?.sum(D::Minus1)?
        - (a as f64) * 0.5 * (2.0 * std::f64::consts::PI).ln();
    let log_pi = candle_nn::ops::log_softmax(&forward.logits, D::Minus1)?;
    let joint = (log_pi + log_normal?)?;
    let nll = (joint.log_sum_exp(D::Minus1)?.mean_all()? * (-1.0 / a as f64))?;
    let refine = (&forward.refined - targets)?.sqr()?.mean_all()?;
    let chunk = forward.refined.reshape((s, horizon, ACTION_DIMS))?;
    let smoothness = if horizon > 1 {
        (chunk.narrow(1, 1, horizon - 1)? - chunk.narrow(1, 0, horizon - 1)?)?
            .sqr()?
            .mean_all()?
    } else {
        Tensor::zeros((), forward.refined.dtype(), forward.refined.device())?
    };
    // BCE with logits: softplus(l) − y·l, softplus computed stably as max(l, 0) + ln(1 + e^−|l|).
    let gripper = match &forward.gripper_logits {
        Some(l) => {
            let softplus = (l.relu()? + (l.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
            (softplus - (l * &batch.gripper_targets)?)?.mean_all()?
        }
        None => Tensor::zeros((), forward.refined.dtype(), forward.refined.device())?,
    };
    let total = (((&nll + (&refine * weights.refine)?)? + (&smoothness * weights.smoothness)?)? + &gripper)?;
    Ok(Loss {
        nll,
        refine,
        smoothness,
        gripper,
        total,
    })
}

/// Denormalized refined ΔΠ of every sample (`[S][H·16]`), as the daemon would output it.
/// With a Bernoulli gripper head its decisions (1 where the logit is ≥ 0) replace the gripper
/// dimensions, as in the daemon.
pub fn denormalized_actions(forward: &Forward, norm: &Normalization) -> Result<Vec<Vec<f32>>> {
    let rows: Vec<Vec<f32>> = forward.refined.to_dtype(DType::F32)?.to_vec2()?;
    let gripper: Option<Vec<Vec<f32>>> = match &forward.gripper_logits {
        Some(l) => Some(l.to_dtype(DType::F32)?.to_vec2()?),
        None => None,
    };
    Ok(rows
        .into_iter()
        .enumerate()
        .map(|(sample, r)| {
            r.iter()
                .enumerate()
                .map(|(i, x)| {
                    let dim = i % ACTION_DIMS;
                    match &gripper {
                        Some(g) if dim >= JOINT_COUNT => {
                            let logit = g[sample][(i / ACTION_DIMS) * ARM_COUNT + dim - JOINT_COUNT];
                            (logit >= 0.0) as u8 as f32
                        }
                        _ => x * norm.action.1[dim] + norm.action.0[dim],
                    }
                })
                .collect()
        })
        .collect())
}
