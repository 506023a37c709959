//! Allocation-free DGV inference (paper §4.3–4.4): node encoders → GAT local update of the
//! perturbed nodes → typed spatial GCN (L layers, per step, cached) → temporal self-attention
//! per node over the window (causal, lag-encoded) → readout → GMM decoder (M modes, diagonal)
//! → MLP refinement → ΔΠ.
//!
//! Every buffer is sized at [`DgvNetwork::new`] for the window and the object maximum. The
//! spatial embeddings, keys and values of a step are computed once, when the step enters the
//! window ([`DgvNetwork::encode_newest`]); [`DgvNetwork::recompute_window`] recomputes them for
//! every step (the reference the cached path is tested against, and the "full recompute" the
//! benchmark compares with).

// Row-major buffers indexed in parallel: index loops read better than zipped iterators.
#![allow(clippy::needless_range_loop)]

use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};

use super::graph::{
    EdgeKind, GraphStep, GraphWindow, EDGE_KINDS, HAND_GEOMETRY_DIMS, JOINT_FEATURES, JOINT_NODES,
    JOINT_NODES_PER_ARM, OBJECT_FEATURES,
};
use super::linalg::{relu, softmax, Dense};
use super::model::{Architecture, ModelSpec, ModelWeights, ACTION_DIMS, MLP_OBJECT_SLOTS, PROPRIO_DIMS};

/// GAT LeakyReLU slope.
pub const GAT_NEGATIVE_SLOPE: f32 = 0.2;

/// Per-step cache: spatial embeddings, temporal keys and values (`[nodes × D]` each).
#[derive(Debug, Clone)]
struct StepCache {
    spatial: Vec<f32>,
    key: Vec<f32>,
    value: Vec<f32>,
}

/// What the network proposes for one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionChunk {
    /// `[H × 16]`: per step 14 joint increments (rad) then 2 gripper commands in [0, 1].
    pub actions: Vec<f32>,
    /// Mixture weights π of the M modes.
    pub mode_weights: Vec<f32>,
    /// The mode whose mean was used.
    pub mode: usize,
}

/// The GAT fusion of one perturbed node (paper §4.3): `x_v` is the encoded new observation,
/// `neighbours` the encoded neighbours. Returns `x_v + ELU(Σ_j α_vj W h_j)` over
/// `{v} ∪ N(v)`, with `e_vj = LeakyReLU(aᵀ[W x_v ‖ W h_j])` and α the softmax of e. `w` is
/// the `[D, D]` layer W, `a` is `[2D]`; `wh` (`[(1 + |N|) × D]`), `scores` (`[1 + |N|]`) and `out`
/// (`[D]`) are scratch / output.
pub fn gat_fuse(
    x_v: &[f32],
    neighbours: &mut dyn Iterator<Item = &[f32]>,
    w: &Dense,
    a: &[f32],
    wh: &mut [f32],
    scores: &mut [f32],
    out: &mut [f32],
) -> usize {
    let d = x_v.len();
    w.apply(x_v, 1, &mut wh[..d]);
    let mut n = 1;
    for h in neighbours {
        w.apply(h, 1, &mut wh[n * d..(n + 1) * d]);
        n += 1;
    }
    let query: f32 = a[..d].iter().zip(&wh[..d]).map(|(x, y)| x * y).sum();
    for j in 0..n {
        let key: f32 = a[d..]
            .iter()
            .zip(&wh[j * d..(j + 1) * d])
            .map(|(x, y)| x * y)
            .sum();
        let e = query + key;
        scores[j] = if e > 0.0 { e } else { GAT_NEGATIVE_SLOPE * e };
    }
    softmax(&mut scores[..n]);
    for (k, o) in out.iter_mut().enumerate() {
        let fused: f32 = (0..n).map(|j| scores[j] * wh[j * d + k]).sum();
        let elu = if fused > 0.0 { fused } else { fused.exp() - 1.0 };
        *o = x_v[k] + elu;
    }
    n
}

/// One GCN layer: message weights (self, then one per [`EdgeKind`]) and bias.
struct GcnLayer {
    weights: [Dense; EDGE_KINDS + 1],
    bias: Vec<f32>,
}

/// The graph network's weights (DGV architecture).
struct GraphParams {
    joint_encoder: Dense,
    object_encoder: Dense,
    gat_weight: Dense,
    gat_attention: Vec<f32>,
    gcn: Vec<GcnLayer>,
    query: Dense,
    key: Dense,
    value: Dense,
    output: Dense,
    object_score: Vec<f32>,
    /// ReLU layers between the graph readout and the heads (`readout.mlp.{i}`).
    readout_layers: Vec<Dense>,
}

/// What computes the readout.
enum Body {
    Graph(Box<GraphParams>),
    /// MLP-BC: input layer, hidden layer.
    Mlp(Dense, Dense),
}

/// Weights resolved by name once, at start-up.
struct Params {
    body: Body,
    decoder_hidden: Dense,
    decoder_output: Dense,
    refine_hidden: Dense,
    refine_output: Dense,
    /// The Bernoulli gripper head (models trained with it).
    gripper: Option<Dense>,
    joint_norm: (Vec<f32>, Vec<f32>),
    object_norm: (Vec<f32>, Vec<f32>),
    action_norm: (Vec<f32>, Vec<f32>),
}

impl Params {
    fn resolve(w: &ModelWeights) -> Self {
        let t = |name: &str| w.get(name).to_vec();
        let pair =
            |prefix: &str, a: &str, b: &str| (t(&format!("{prefix}.{a}")), t(&format!("{prefix}.{b}")));
        let shapes: std::collections::HashMap<String, Vec<usize>> =
            w.spec.tensor_shapes().into_iter().collect();
        // `{prefix}.weight` (`[out, in]`), with `{prefix}.bias` where `bias`.
        let dense = |prefix: &str, bias: bool| {
            let weight = format!("{prefix}.weight");
            let shape = &shapes[&weight];
            let b = bias.then(|| w.get(&format!("{prefix}.bias")));
            Dense::new(w.get(&weight), b, shape[0], shape[1])
        };
        let kinds = [
            "self",
            "joint_joint",
            "object_to_joint",
            "joint_to_object",
            "object_object",
        ];
        let body = match w.spec.architecture {
            Architecture::MlpBc => Body::Mlp(dense("mlp.input", true), dense("mlp.hidden", true)),
            Architecture::Dgv => Body::Graph(Box::new(GraphParams {
                joint_encoder: dense("encoder.joint", true),
                object_encoder: dense("encoder.object", true),
                gat_weight: dense("gat", false),
                gat_attention: t("gat.attention"),
                gcn: (0..w.spec.layers)
                    .map(|l| GcnLayer {
                        weights: kinds.map(|k| dense(&format!("gcn.{l}.{k}"), false)),
                        bias: t(&format!("gcn.{l}.bias")),
                    })
                    .collect(),
                query: dense("temporal.query", false),
                key: dense("temporal.key", false),
                value: dense("temporal.value", false),
                output: dense("temporal.output", false),
                object_score: t("readout.object_score.weight"),
                readout_layers: (0..w.spec.readout_layers)
                    .map(|i| dense(&format!("readout.mlp.{i}"), true))
                    .collect(),
            })),
        };
        Self {
            body,
            decoder_hidden: dense("decoder.hidden", true),
            decoder_output: dense("decoder.output", true),
            refine_hidden: dense("refine.hidden", true),
            refine_output: dense("refine.output", true),
            gripper: w.spec.bernoulli_gripper.then(|| dense("gripper", true)),
            joint_norm: pair("norm.joint", "mean", "std"),
            object_norm: pair("norm.object", "mean", "std"),
            action_norm: pair("norm.action", "mean", "std"),
        }
    }
}

/// The network with its weights laid out for inference and its scratch.
pub struct DgvNetwork {
    spec: ModelSpec,
    p: Params,
    max_nodes: usize,
    caches: Vec<StepCache>,
    /// `W_k · lag[l]` and `W_v · lag[l]` per lag (`[W × D]`).
    lag_key: Vec<f32>,
    lag_value: Vec<f32>,
    // Scratch.
    normalized: Vec<f32>,
    h: Vec<f32>,
    next: Vec<f32>,
    messages: Vec<f32>,
    degree: Vec<f32>,
    gat_wh: Vec<f32>,
    gat_scores: Vec<f32>,
    gat_out: Vec<f32>,
    fused: Vec<f32>,
    query: Vec<f32>,
    context: Vec<f32>,
    attended: Vec<f32>,
    lag_scores: Vec<f32>,
    lag_slots: Vec<(usize, usize, usize)>,
    /// The graph readout before the readout layers (DGV).
    graph_readout: Vec<f32>,
    /// Between two readout layers (`[decoder_hidden]`).
    readout_scratch: Vec<f32>,
    readout: Vec<f32>,
    hidden: Vec<f32>,
    /// The mode logits, then the chosen mode's means (`[M + H·16]`).
    decoded: Vec<f32>,
    refine_in: Vec<f32>,
    refine_out: Vec<f32>,
    gripper_logits: Vec<f32>,
    chunk: ActionChunk,
    last_gat_ns: u64,
}

fn rows(buffer: &[f32], d: usize, from: usize, count: usize) -> &[f32] {
    &buffer[from * d..(from + count) * d]
}

impl DgvNetwork {
    /// Lays out `weights` for a window of `window` steps (≤ the model's) and `max_objects`.
    pub fn new(weights: ModelWeights, window: usize, max_objects: usize) -> Self {
        let spec = weights.spec;
        assert!(
            window <= spec.window,
            "window {window} > the model's lag table {}",
            spec.window
        );
        let d = spec.hidden;
        let n = JOINT_NODES + max_objects;
        let cache = StepCache {
            spatial: vec![0.0; n * d],
            key: vec![0.0; n * d],
            value: vec![0.0; n * d],
        };
        let mut lag_key = vec![0.0; spec.window * d];
        let mut lag_value = vec![0.0; spec.window * d];
        let p = Params::resolve(&weights);
        if let Body::Graph(g) = &p.body {
            let lag = weights.get("temporal.lag");
            g.key.apply(lag, spec.window, &mut lag_key);
            g.value.apply(lag, spec.window, &mut lag_value);
        }
        let a = spec.action_len();
        Self {
            max_nodes: n,
            caches: vec![cache; window],
            lag_key,
            lag_value,
            normalized: vec![0.0; (n * OBJECT_FEATURES.max(JOINT_FEATURES)).max(spec.mlp_input())],
            h: vec![0.0; n * d],
            next: vec![0.0; n * d],
            messages: vec![0.0; (EDGE_KINDS + 1) * n * d],
            degree: vec![0.0; EDGE_KINDS * n],
            gat_wh: vec![0.0; n * d],
            gat_scores: vec![0.0; n],
            gat_out: vec![0.0; d],
            fused: vec![0.0; max_objects * d],
            query: vec![0.0; n * d],
            context: vec![0.0; n * d],
            attended: vec![0.0; n * d],
            lag_scores: vec![0.0; window],
            lag_slots: vec![(0, 0, 0); window],
            graph_readout: vec![0.0; spec.graph_readout()],
            readout_scratch: vec![0.0; spec.decoder_hidden],
            readout: vec![0.0; spec.readout()],
            hidden: vec![0.0; spec.decoder_hidden],
            decoded: vec![0.0; spec.modes + a],
            refine_in: vec![0.0; spec.readout() + a],
            refine_out: vec![0.0; a],
            gripper_logits: vec![0.0; spec.gripper_logits()],
            chunk: ActionChunk {
                actions: vec![0.0; a],
                mode_weights: vec![0.0; spec.modes],
                mode: 0,
            },
            last_gat_ns: 0,
            spec,
            p,
        }
    }

    /// Time the GAT local update took in the last encoded step (ns).
    pub fn last_gat_ns(&self) -> u64 {
        self.last_gat_ns
    }

    /// The model's dimensions.
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// Most nodes per step.
    pub fn max_nodes(&self) -> usize {
        self.max_nodes
    }

    /// Encoder + GAT + GCN for one step into cache `slot` (nothing for MLP-BC, which reads
    /// the newest step's features directly).
    fn encode_step(&mut self, step: &GraphStep, slot: usize) {
        let Body::Graph(g) = &self.p.body else {
            self.last_gat_ns = 0;
            return;
        };
        let d = self.spec.hidden;
        let n = step.node_count();
        // Normalized features → type-specific encoders → ReLU: layer-0 embeddings in `h`.
        let (jm, js) = (&self.p.joint_norm.0, &self.p.joint_norm.1);
        for (i, (x, y)) in self.normalized.iter_mut().zip(&step.joint_features).enumerate() {
            let f = i % JOINT_FEATURES;
            *x = (y - jm[f]) / js[f];
        }
        g.joint_encoder
            .apply(&self.normalized, JOINT_NODES, &mut self.h[..JOINT_NODES * d]);
        let objects = step.object_count;
        let (om, os) = (&self.p.object_norm.0, &self.p.object_norm.1);
        for (i, (x, y)) in self
            .normalized
            .iter_mut()
            .zip(&step.object_features[..objects * OBJECT_FEATURES])
            .enumerate()
        {
            let f = i % OBJECT_FEATURES;
            *x = (y - om[f]) / os[f];
        }
        g.object_encoder
            .apply(&self.normalized, objects, &mut self.h[JOINT_NODES * d..n * d]);
        relu(&mut self.h[..n * d]);

        // GAT local update of the perturbed objects (from the un-fused embeddings).
        let t_gat = crate::clock::monotonic_ns();
        let mut any = false;
        for o in 0..objects {
            if !step.perturbed[o] {
                continue;
            }
            any = true;
            let v = JOINT_NODES + o;
            let h = &self.h;
            let mut neighbours = step
                .edges
                .iter()
                .filter(|e| e.dst as usize == v)
                .map(|e| &h[e.src as usize * d..(e.src as usize + 1) * d]);
            gat_fuse(
                &h[v * d..(v + 1) * d],
                &mut neighbours,
                &g.gat_weight,
                &g.gat_attention,
                &mut self.gat_wh,
                &mut self.gat_scores,
                &mut self.gat_out,
            );
            self.fused[o * d..(o + 1) * d].copy_from_slice(&self.gat_out);
        }
        self.last_gat_ns = crate::clock::monotonic_ns() - t_gat;
        if any {
            for o in 0..objects {
                if step.perturbed[o] {
                    let v = JOINT_NODES + o;
                    self.h[v * d..(v + 1) * d].copy_from_slice(&self.fused[o * d..(o + 1) * d]);
                }
            }
        }

        // Typed spatial GCN: h ← h + ReLU(W_self h_i + b + Σ_k mean_w_{j→i, k} W_k h_j).
        self.degree[..EDGE_KINDS * n].fill(0.0);
        for e in &step.edges {
            self.degree[e.kind as usize * n + e.dst as usize] += e.weight;
        }
        let stride = self.max_nodes * d;
        for layer in &g.gcn {
            for (k, w) in layer.weights.iter().enumerate() {
                // Self messages for every node; an edge kind's only from the nodes it leaves.
                let sources = match k {
                    0 => 0..n,
                    _ if EDGE_SOURCE_IS_JOINT[k - 1] => 0..JOINT_NODES,
                    _ => JOINT_NODES..n,
                };
                let rows = sources.len();
                w.apply(
                    &self.h[sources.start * d..sources.end * d],
                    rows,
                    &mut self.messages[k * stride + sources.start * d..k * stride + sources.end * d],
                );
            }
            // Slices zipped rather than indexed, so that the element loops vectorize (the
            // same operations per element, in the same order).
            let bias = &layer.bias;
            for (next, own) in self.next[..n * d]
                .chunks_exact_mut(d)
                .zip(self.messages[..n * d].chunks_exact(d))
            {
                for ((x, m), b) in next.iter_mut().zip(own).zip(bias) {
                    *x = m + b;
                }
            }
            for e in &step.edges {
                let k = e.kind as usize;
                let (src, dst) = (e.src as usize, e.dst as usize);
                let scale = e.weight / self.degree[k * n + dst];
                let m = &self.messages[(k + 1) * stride + src * d..(k + 1) * stride + (src + 1) * d];
                for (x, m) in self.next[dst * d..(dst + 1) * d].iter_mut().zip(m) {
                    *x += scale * m;
                }
            }
            for (h, next) in self.h[..n * d].iter_mut().zip(&self.next[..n * d]) {
                *h += next.max(0.0);
            }
        }

        // Cache: spatial embedding, key and value of every node of this step.
        let cache = &mut self.caches[slot];
        cache.spatial[..n * d].copy_from_slice(&self.h[..n * d]);
        g.key.apply(&self.h[..n * d], n, &mut cache.key[..n * d]);
        g.value.apply(&self.h[..n * d], n, &mut cache.value[..n * d]);
    }

    /// Computes the cache of the newest step only (the incremental path).
    pub fn encode_newest(&mut self, window: &GraphWindow) {
        self.encode_step(window.step(0), window.slot(0));
    }

    /// Recomputes the caches of every step in the window (the reference path).
    pub fn recompute_window(&mut self, window: &GraphWindow) {
        for lag in (0..window.len()).rev() {
            self.encode_step(window.step(lag), window.slot(lag));
        }
    }

    /// Temporal attention for the newest step's nodes, into `attended` (`[n × D]`).
    fn temporal(&mut self, window: &GraphWindow) {
        let d = self.spec.hidden;
        let newest = window.step(0);
        let n = newest.node_count();
        let now = &self.caches[window.slot(0)];
        let Body::Graph(g) = &self.p.body else {
            return;
        };
        if !self.spec.temporal {
            self.attended[..n * d].copy_from_slice(&now.spatial[..n * d]);
            return;
        }
        g.query.apply(&now.spatial[..n * d], n, &mut self.query[..n * d]);
        let scale = 1.0 / (d as f32).sqrt();
        let lags = window.len().min(self.caches.len());
        for i in 0..n {
            // Where node i sits in each step of the window (joints: same slot; objects: by id).
            let mut count = 0;
            for lag in 0..lags {
                let step = window.step(lag);
                let index = if i < JOINT_NODES {
                    Some(i)
                } else {
                    step.find_object(newest.object_ids[i - JOINT_NODES])
                        .map(|o| JOINT_NODES + o)
                };
                if let Some(index) = index {
                    self.lag_slots[count] = (lag, window.slot(lag), index);
                    count += 1;
                }
            }
            let q = &self.query[i * d..(i + 1) * d];
            for (s, &(lag, slot, index)) in self.lag_slots[..count].iter().enumerate() {
                let k = &self.caches[slot].key[index * d..(index + 1) * d];
                let lk = &self.lag_key[lag * d..(lag + 1) * d];
                self.lag_scores[s] = scale * (0..d).map(|c| q[c] * (k[c] + lk[c])).sum::<f32>();
            }
            softmax(&mut self.lag_scores[..count]);
            let ctx = &mut self.context[i * d..(i + 1) * d];
            ctx.fill(0.0);
            for (s, &(lag, slot, index)) in self.lag_slots[..count].iter().enumerate() {
                let v = &self.caches[slot].value[index * d..(index + 1) * d];
                let lv = &self.lag_value[lag * d..(lag + 1) * d];
                let w = self.lag_scores[s];
                for ((x, v), lv) in ctx.iter_mut().zip(v).zip(lv) {
                    *x += w * (v + lv);
                }
            }
        }
        g.output
            .apply(&self.context[..n * d], n, &mut self.attended[..n * d]);
        let spatial = &self.caches[window.slot(0)].spatial;
        for i in 0..n * d {
            self.attended[i] += spatial[i];
        }
    }

    /// Readout, GMM decoder and refinement for the newest step; `proprio` is the 14 joint
    /// positions (rad) and the 2 gripper widths / 0.08.
    fn decode(&mut self, window: &GraphWindow, proprio: &[f32; PROPRIO_DIMS], sample: Option<&mut u64>) {
        let d = self.spec.hidden;
        let newest = window.step(0);
        let objects = newest.object_count;
        match &self.p.body {
            Body::Graph(g) => {
                // Readout: mean of each arm's joint nodes, attention-pooled objects,
                // proprioception.
                let out = &mut self.graph_readout;
                out.fill(0.0);
                for arm in 0..2 {
                    for j in 0..JOINT_NODES_PER_ARM {
                        let node = arm * JOINT_NODES_PER_ARM + j;
                        for c in 0..d {
                            out[arm * d + c] += self.attended[node * d + c] / JOINT_NODES_PER_ARM as f32;
                        }
                    }
                }
                if objects > 0 {
                    let w = &g.object_score;
                    for o in 0..objects {
                        let z = rows(&self.attended, d, JOINT_NODES + o, 1);
                        self.gat_scores[o] = (0..d).map(|c| w[c] * z[c]).sum();
                    }
                    softmax(&mut self.gat_scores[..objects]);
                    for o in 0..objects {
                        for c in 0..d {
                            out[2 * d + c] += self.gat_scores[o] * self.attended[(JOINT_NODES + o) * d + c];
                        }
                    }
                }
                out[3 * d..3 * d + PROPRIO_DIMS].copy_from_slice(proprio);
                if self.spec.hand_geometry {
                    // Each arm's grasp node in its own slot, then the hands' geometry.
                    let from = 3 * d + PROPRIO_DIMS;
                    for arm in 0..2 {
                        let node = arm * JOINT_NODES_PER_ARM + JOINT_NODES_PER_ARM - 1;
                        out[from + arm * d..from + (arm + 1) * d].copy_from_slice(rows(
                            &self.attended,
                            d,
                            node,
                            1,
                        ));
                    }
                    out[from + 2 * d..from + 2 * d + HAND_GEOMETRY_DIMS]
                        .copy_from_slice(&newest.hand_geometry);
                }
                if self.spec.object_slots {
                    // Each arm's graspable object (nearest its base) in its own slot (zeros: none).
                    let from = out.len() - 2 * d;
                    for (arm, object) in newest.hand_objects.iter().enumerate() {
                        let slot = &mut out[from + arm * d..from + (arm + 1) * d];
                        match object {
                            Some(o) => slot.copy_from_slice(rows(&self.attended, d, JOINT_NODES + o, 1)),
                            None => slot.fill(0.0),
                        }
                    }
                }
                readout_layers(
                    &g.readout_layers,
                    &self.graph_readout,
                    &mut self.readout_scratch,
                    &mut self.readout,
                );
            }
            Body::Mlp(input, hidden) => {
                let x = &mut self.normalized[..self.spec.mlp_input()];
                mlp_input(newest, &self.p.joint_norm, &self.p.object_norm, proprio, x);
                two_layer_mlp(x, input, hidden, &mut self.h[..d], &mut self.readout);
                relu(&mut self.readout);
            }
        }

        // GMM decoder: the mode logits first, then the means of the chosen mode only (the
        // other modes' means and every log-std are the training loss's, not the plan's).
        let (r, a, m) = (self.spec.readout(), self.spec.action_len(), self.spec.modes);
        self.p.decoder_hidden.apply(&self.readout, 1, &mut self.hidden);
        relu(&mut self.hidden);
        self.p
            .decoder_output
            .apply_columns(&self.hidden, 1, 0..m, &mut self.decoded[..m]);
        self.chunk.mode_weights.copy_from_slice(&self.decoded[..m]);
        softmax(&mut self.chunk.mode_weights);
        let mode = match sample {
            None => (0..m)
                .max_by(|&x, &y| self.chunk.mode_weights[x].total_cmp(&self.chunk.mode_weights[y]))
                .unwrap_or(0),
            Some(state) => {
                let u = uniform(state);
                let mut acc = 0.0;
                (0..m)
                    .find(|&k| {
                        acc += self.chunk.mode_weights[k];
                        u < acc
                    })
                    .unwrap_or(m - 1)
            }
        };
        self.chunk.mode = mode;
        let means = m + mode * a..m + (mode + 1) * a;
        self.p
            .decoder_output
            .apply_columns(&self.hidden, 1, means, &mut self.decoded[m..m + a]);
        let mean = &self.decoded[m..m + a];

        // Refinement: ΔΠ = μ + MLP([readout ‖ μ]).
        self.refine_in[..r].copy_from_slice(&self.readout);
        self.refine_in[r..].copy_from_slice(mean);
        two_layer_mlp(
            &self.refine_in,
            &self.p.refine_hidden,
            &self.p.refine_output,
            &mut self.hidden,
            &mut self.refine_out,
        );
        let (am, asd) = (&self.p.action_norm.0, &self.p.action_norm.1);
        for i in 0..a {
            let dim = i % ACTION_DIMS;
            let normalized = self.decoded[m + i] + self.refine_out[i];
            self.chunk.actions[i] = normalized * asd[dim] + am[dim];
        }
        if let Some(head) = &self.p.gripper {
            // The Bernoulli head decides: closed where P(closed) ≥ 0.5.
            head.apply(&self.readout, 1, &mut self.gripper_logits);
            for (k, logits) in self.gripper_logits.chunks_exact(ARM_COUNT).enumerate() {
                for (arm, &logit) in logits.iter().enumerate() {
                    self.chunk.actions[k * ACTION_DIMS + JOINT_COUNT + arm] = (logit >= 0.0) as u8 as f32;
                }
            }
        }
    }

    /// Infers ΔΠ for the newest step of `window`, assuming its cache is up to date (call
    /// [`encode_newest`](Self::encode_newest) first). `sample`: a PRNG state for seeded
    /// sampling of the mode; `None` takes the most likely mode's mean.
    pub fn infer(
        &mut self,
        window: &GraphWindow,
        proprio: &[f32; PROPRIO_DIMS],
        sample: Option<&mut u64>,
    ) -> &ActionChunk {
        self.temporal(window);
        self.decode(window, proprio, sample);
        &self.chunk
    }

    /// The chunk of the last [`infer`](Self::infer).
    pub fn chunk(&self) -> &ActionChunk {
        &self.chunk
    }

    /// The newest step's spatio-temporal embeddings (`[nodes × D]`) of the last
    /// [`infer`](Self::infer).
    pub fn embeddings(&self, nodes: usize) -> &[f32] {
        &self.attended[..nodes * self.spec.hidden]
    }
}

/// The MLP-BC baseline's flattened input of `step` into `x`: normalized joint features, the
/// first [`MLP_OBJECT_SLOTS`] objects' normalized features (0 — the training mean — for empty
/// slots), the proprioception, then (when `x` has room for it: a model trained with
/// `hand_geometry`) the step's hand geometry.
pub fn mlp_input(
    step: &GraphStep,
    joint_norm: &(Vec<f32>, Vec<f32>),
    object_norm: &(Vec<f32>, Vec<f32>),
    proprio: &[f32; PROPRIO_DIMS],
    x: &mut [f32],
) {
    let (joints, rest) = x.split_at_mut(JOINT_NODES * JOINT_FEATURES);
    let (objects, tail) = rest.split_at_mut(MLP_OBJECT_SLOTS * OBJECT_FEATURES);
    for (i, (x, y)) in joints.iter_mut().zip(&step.joint_features).enumerate() {
        let f = i % JOINT_FEATURES;
        *x = (y - joint_norm.0[f]) / joint_norm.1[f];
    }
    objects.fill(0.0);
    let n = step.object_count.min(MLP_OBJECT_SLOTS) * OBJECT_FEATURES;
    for (i, (x, y)) in objects[..n].iter_mut().zip(&step.object_features).enumerate() {
        let f = i % OBJECT_FEATURES;
        *x = (y - object_norm.0[f]) / object_norm.1[f];
    }
    let (proprio_slots, geometry) = tail.split_at_mut(PROPRIO_DIMS);
    proprio_slots.copy_from_slice(proprio);
    geometry.copy_from_slice(&step.hand_geometry[..geometry.len()]);
}

/// `y` = the ReLU layers `layers` applied to `x` in turn (`y` = `x` without layers); `scratch`
/// holds each layer's input after the first.
fn readout_layers(layers: &[Dense], x: &[f32], scratch: &mut [f32], y: &mut [f32]) {
    let Some((first, rest)) = layers.split_first() else {
        y.copy_from_slice(x);
        return;
    };
    first.apply(x, 1, y);
    relu(y);
    for layer in rest {
        scratch.copy_from_slice(y);
        layer.apply(scratch, 1, y);
        relu(y);
    }
}

/// `y = W₂ · ReLU(W₁ · x + b₁) + b₂` for one input vector.
fn two_layer_mlp(x: &[f32], first: &Dense, second: &Dense, hidden: &mut [f32], y: &mut [f32]) {
    first.apply(x, 1, hidden);
    relu(hidden);
    second.apply(hidden, 1, y);
}

fn uniform(state: &mut u64) -> f32 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

const _: () = assert!(EdgeKind::JointJoint as usize == 0 && EDGE_KINDS == 4);

/// Per [`EdgeKind`], whether its edges leave a joint node (else an object node): a kind's
/// messages are computed for those nodes only.
const EDGE_SOURCE_IS_JOINT: [bool; EDGE_KINDS] = [true, false, true, false];
const _: () = assert!(
    EdgeKind::ObjectToJoint as usize == 1
        && EdgeKind::JointToObject as usize == 2
        && EdgeKind::ObjectObject as usize == 3
);
