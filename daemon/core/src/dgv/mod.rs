//! The DGV planning core (paper §4.2–4.4): the spatio-temporal [`graph`] window with the
//! perturbation metric, the allocation-free [`network`] (GAT local update, typed spatial GCN,
//! temporal attention, GMM decoder, refinement), its [`model`] file, and the dense kernel
//! ([`linalg`]). [`DgvPlanner`] is the stage the pipeline calls: one step in, ΔΠ out.
//!
//! ```
//! use dgv_core::dgv::{model::{Architecture, ModelSpec, ModelWeights}, DgvPlanner, graph::GraphSettings};
//! use dgv_robot::robot::RobotModel;
//! let robot = RobotModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/robots/dual_panda.urdf").as_ref(), 16).unwrap();
//! let spec = ModelSpec { architecture: Architecture::Dgv, hidden: 16, layers: 2, window: 4, modes: 3, horizon: 4, decoder_hidden: 32,
//!                        temporal: true, local_update: true, joint_object_edges: true, joint_velocity: true,
//!                        grasp_offset: false, hand_geometry: false,
//!                        bernoulli_gripper: false, readout_layers: 0, object_slots: false };
//! let settings = GraphSettings { perturbation_threshold: 0.05, operating_distance_m: 0.25,
//!                                local_update: true, joint_object_edges: true, joint_velocity: true, grasp_offset: false,
//!                                rebuild_period: 10 };
//! let mut planner = DgvPlanner::new(ModelWeights::random(spec, 1), 4, 16, settings, robot);
//! let mut state = dgv_ipc::JointState::zeroed();
//! state.position_rad = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
//! let chunk = planner.tick(&state, None, true);
//! assert_eq!(chunk.actions.len(), 4 * 16);
//! ```

pub mod ensemble;
pub mod graph;
pub mod linalg;
pub mod model;
pub mod network;

use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};
use dgv_ipc::{JointState, PerceptionPriors};
use nalgebra::Isometry3;

use crate::config::{AblationSwitches, Config, ConfigError};
use dgv_robot::robot::RobotModel;
use ensemble::ChunkEnsemble;
use graph::{GraphSettings, GraphWindow};
use model::{ModelWeights, PROPRIO_DIMS};
use network::{ActionChunk, DgvNetwork};

/// The graph-window stage on its own: FK of the measured state, then the next
/// [`GraphStep`](graph::GraphStep) of the window. The planner runs it every cycle; the trainer
/// (`dgv train`) replays recorded episodes through the same stage, so the features a model is
/// trained on are built by the code that builds them at run time.
pub struct GraphStage {
    window: GraphWindow,
    robot: RobotModel,
    frames: Vec<Isometry3<f64>>,
}

impl GraphStage {
    /// A stage for a window of `window` steps and up to `max_objects` objects.
    pub fn new(window: usize, max_objects: usize, settings: GraphSettings, robot: RobotModel) -> Self {
        Self {
            window: GraphWindow::new(window, max_objects, settings, &robot.kinematics, &robot.collision),
            frames: robot.kinematics.frame_buffer(),
            robot,
        }
    }

    /// FK of `state`, perturbation metric and the new step.
    pub fn push(&mut self, state: &JointState, priors: Option<&PerceptionPriors>) -> &graph::GraphStep {
        self.robot
            .kinematics
            .compute(&state.position_rad, &mut self.frames);
        self.window
            .push(state, &self.frames, priors, &mut self.robot.collision)
    }

    /// The graph window.
    pub fn window(&self) -> &GraphWindow {
        &self.window
    }

    /// The robot model (its collision model holds the newest step's link–object distances).
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// Forgets the window (task reset).
    pub fn reset(&mut self) {
        self.window.clear();
    }
}

/// The graph settings the config asks for, its unset ablation switches those of the full
/// DGV ([`AblationSwitches::FULL`]).
pub fn graph_settings(config: &Config) -> GraphSettings {
    graph_settings_with(config, config.model.switches_over(AblationSwitches::FULL))
}

/// The graph settings of the config with the ablation switches `switches`.
pub fn graph_settings_with(config: &Config, switches: AblationSwitches) -> GraphSettings {
    GraphSettings {
        perturbation_threshold: config.graph.perturbation_threshold,
        operating_distance_m: config.graph.operating_distance_m,
        local_update: switches.local_update,
        joint_object_edges: switches.joint_object_edges,
        joint_velocity: switches.joint_velocity,
        grasp_offset: switches.grasp_offset,
        rebuild_period: config.graph.rebuild_period,
    }
}

/// The proprioceptive input appended to the readout: the 14 joint positions (rad) and the two
/// gripper widths over the open width.
pub fn proprioception(state: &JointState) -> [f32; PROPRIO_DIMS] {
    let mut proprio = [0.0f32; PROPRIO_DIMS];
    for (p, q) in proprio.iter_mut().zip(&state.position_rad) {
        *p = *q as f32;
    }
    for arm in 0..ARM_COUNT {
        proprio[JOINT_COUNT + arm] = (state.gripper_width_m[arm] / crate::hold::GRIPPER_OPEN_WIDTH_M) as f32;
    }
    proprio
}

/// Graph stage + network (+ the temporal ensemble of its chunks).
pub struct DgvPlanner {
    graph: GraphStage,
    network: DgvNetwork,
    sampling: Option<u64>,
    ensemble: ChunkEnsemble,
}

impl DgvPlanner {
    /// A planner for a window of `window` steps and up to `max_objects` objects.
    pub fn new(
        weights: ModelWeights,
        window: usize,
        max_objects: usize,
        settings: GraphSettings,
        robot: RobotModel,
    ) -> Self {
        let horizon = weights.spec.horizon;
        Self {
            graph: GraphStage::new(window, max_objects, settings, robot),
            network: DgvNetwork::new(weights, window, max_objects),
            sampling: None,
            ensemble: ChunkEnsemble::new(horizon, model::ACTION_DIMS, 1, 0.0),
        }
    }

    /// Blend the last `chunks` chunks (1: none), a chunk `a` cycles old weighted by
    /// `exp(−decay · a)` (see [`ensemble`]).
    pub fn set_ensemble(&mut self, chunks: usize, decay: f64) {
        self.ensemble = ChunkEnsemble::new(self.network.spec().horizon, model::ACTION_DIMS, chunks, decay);
    }

    /// Seeded sampling of the GMM mode instead of the most likely one.
    pub fn set_sampling_seed(&mut self, seed: Option<u64>) {
        self.sampling = seed.map(|s| s | 1);
    }

    /// The graph window.
    pub fn window(&self) -> &GraphWindow {
        self.graph.window()
    }

    /// The network.
    pub fn network(&self) -> &DgvNetwork {
        &self.network
    }

    /// The robot model (its collision model holds the newest step's link–object distances).
    pub fn robot(&self) -> &RobotModel {
        self.graph.robot()
    }

    /// Forgets the window and the kept chunks (task reset).
    pub fn reset(&mut self) {
        self.graph.reset();
        self.ensemble.reset();
    }

    /// A planner as the config asks for it: the ablation switches the config leaves unset are
    /// the model file's, and one it sets must agree with the model file, as the window must.
    pub fn from_config(
        config: &Config,
        weights: ModelWeights,
        robot: RobotModel,
    ) -> Result<Self, ConfigError> {
        let spec = weights.spec;
        let m = &config.model;
        // The graph's switches bind only the graph network; the node-feature switches bind
        // MLP-BC too, which reads the node features.
        let graph_network = spec.architecture == model::Architecture::Dgv;
        for (key, configured, trained, checked) in [
            ("model.temporal", m.temporal, spec.temporal, graph_network),
            (
                "model.local_update",
                m.local_update,
                spec.local_update,
                graph_network,
            ),
            (
                "model.joint_object_edges",
                m.joint_object_edges,
                spec.joint_object_edges,
                graph_network,
            ),
            (
                "model.joint_velocity",
                m.joint_velocity,
                spec.joint_velocity,
                true,
            ),
            ("model.grasp_offset", m.grasp_offset, spec.grasp_offset, true),
        ] {
            if let Some(configured) = configured.filter(|&c| checked && c != trained) {
                return Err(ConfigError::OutOfRange {
                    key: key.into(),
                    value: configured.to_string(),
                    allowed: format!(
                        "{trained} only: the model file was trained with {} = {trained} (leave the key unset to take the model's)",
                        key.trim_start_matches("model.")
                    ),
                });
            }
        }
        let trained = AblationSwitches {
            temporal: spec.temporal,
            local_update: spec.local_update,
            joint_object_edges: spec.joint_object_edges,
            joint_velocity: spec.joint_velocity,
            grasp_offset: spec.grasp_offset,
        };
        if config.graph.window > spec.window {
            return Err(ConfigError::OutOfRange {
                key: "graph.window".into(),
                value: config.graph.window.to_string(),
                allowed: format!("1..={} (the model's temporal lag table)", spec.window),
            });
        }
        let settings = graph_settings_with(config, m.switches_over(trained));
        let mut planner = Self::new(
            weights,
            config.graph.window,
            config.graph.max_objects,
            settings,
            robot,
        );
        if m.ensemble_chunks > spec.horizon {
            return Err(ConfigError::OutOfRange {
                key: "model.ensemble_chunks".into(),
                value: m.ensemble_chunks.to_string(),
                allowed: format!(
                    "1..={} (the model's horizon: an older chunk proposes nothing for the period now)",
                    spec.horizon
                ),
            });
        }
        planner.set_sampling_seed((m.sampling_seed != 0).then_some(m.sampling_seed));
        planner.set_ensemble(m.ensemble_chunks, m.ensemble_decay);
        Ok(planner)
    }

    /// Graph-window stage: FK of `state`, perturbation metric and the new step.
    pub fn push(&mut self, state: &JointState, priors: Option<&PerceptionPriors>) {
        self.graph.push(state, priors);
    }

    /// GNN stage for the newest step (after [`push`](Self::push)): ΔΠ. `incremental`: encode
    /// only the new step and reuse the cached ones; otherwise recompute every step of the
    /// window (same result, more work).
    pub fn infer(&mut self, state: &JointState, incremental: bool) -> &ActionChunk {
        if incremental {
            self.network.encode_newest(self.graph.window());
        } else {
            self.network.recompute_window(self.graph.window());
        }
        let proprio = proprioception(state);
        self.network
            .infer(self.graph.window(), &proprio, self.sampling.as_mut())
    }

    /// [`infer`](Self::infer) for cycle `cycle`, then the plan blended with the chunks of the
    /// cycles before it (`[H × 16]`; the newest chunk itself when the ensemble keeps one).
    pub fn infer_blended(&mut self, state: &JointState, cycle: u64) -> &[f32] {
        self.infer(state, true);
        self.ensemble.blend(cycle, &self.network.chunk().actions)
    }

    /// One cycle: [`push`](Self::push) then [`infer`](Self::infer). `priors`: None for no
    /// objects.
    pub fn tick(
        &mut self,
        state: &JointState,
        priors: Option<&PerceptionPriors>,
        incremental: bool,
    ) -> &ActionChunk {
        self.push(state, priors);
        self.infer(state, incremental)
    }
}
