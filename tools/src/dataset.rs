//! Episodes for training: a recorded MCAP episode replayed through the daemon's own graph stage
//! ([`GraphStage`]), so every [`GraphStep`] the trainer sees is the one `dgvd` would have built
//! from the same messages.
//!
//! One training sample per applied action (one per control step): the joint state it was
//! computed from (matched by sequence), the newest priors received before it, and the action
//! chunk label, ΔΠ in the one meaning of [`dgv_ipc::ActionIncrements`] (the change of the
//! planned joint position over each period from the plan's start), then the gripper command.
//!
//! - A demonstration, DAgger or DART step records the expert's **decision chunk** (an applied
//!   action of two or more samples, docs/labels.md): the label of step `t` is that chunk —
//!   step `k` is its `k`-th period (zero past its end) with its gripper command. It depends on
//!   the commanded position at `t` and the expert's decision only, never on the motion of
//!   whoever drove.
//! - An older recording (one sample per applied action: the step the driver executed) labels
//!   step `t`, position `k`, with the step executed over period `t+k` and its gripper command;
//!   past the end of the episode the arm stays (zero increment, last gripper command).
//!
//! The runtime sums a chunk from the plan's start and passes through it period by period, so a
//! chunk the trainer fits is the plan the runtime executes.
//!
//! An episode starts at its own start command: what a recorder received on joining from
//! before it (the previous episode's newest joint state, priors and applied action, iceoryx2
//! history) is left out.

use std::fmt;
use std::path::{Path, PathBuf};

use dgv_core::dgv::graph::{GraphSettings, GraphStep};
use dgv_core::dgv::model::{ACTION_DIMS, PROPRIO_DIMS};
use dgv_core::dgv::{proprioception, GraphStage};
use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};
use dgv_ipc::{ActionIncrements, JointState, PerceptionPriors, TaskCommand, TaskCommandKind, Topic};
use dgv_robot::robot::RobotModel;

use dgv_recording::{Recording, RecordingError};

/// One recorded episode, as training samples.
#[derive(Debug, Clone)]
pub struct Episode {
    /// Where it came from.
    pub path: PathBuf,
    /// The graph step of every sample.
    pub steps: Vec<GraphStep>,
    /// Proprioception of every sample (as the planner computes it).
    pub proprio: Vec<[f32; PROPRIO_DIMS]>,
    /// Measured joint positions (rad) of every sample.
    pub measured_rad: Vec<[f64; JOINT_COUNT]>,
    /// The first ΔΠ step (rad) of every sample's applied action.
    pub step_rad: Vec<[f64; JOINT_COUNT]>,
    /// The expert's decision chunk (rad per period) of every sample; empty where the applied
    /// action is one executed step (older recordings, or a policy driving without a labeller).
    pub decision_rad: Vec<Vec<[f64; JOINT_COUNT]>>,
    /// Applied gripper commands in [0, 1] of every sample.
    pub gripper: Vec<[f64; ARM_COUNT]>,
    /// The joint states themselves (for replay through the runtime).
    pub joint_states: Vec<JointState>,
    /// The priors each sample saw (index into `priors_messages`), if any.
    pub priors_index: Vec<Option<usize>>,
    /// Every priors message of the episode.
    pub priors_messages: Vec<PerceptionPriors>,
    /// Robosuite's success check at the end of the episode.
    pub success: bool,
    /// The instruction of the episode's own task start (the last in the file; empty without one).
    pub instruction: String,
}

/// An episode that cannot be used.
#[derive(Debug)]
pub enum DatasetError {
    /// The recording cannot be read.
    Recording(PathBuf, RecordingError),
    /// No directory entries or no usable episode.
    Empty(String),
    /// The recording lacks what training needs.
    Incomplete(PathBuf, String),
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Recording(p, e) => write!(f, "{}: {e}", p.display()),
            Self::Empty(what) => write!(f, "no episodes: {what}"),
            Self::Incomplete(p, what) => write!(f, "{}: {what}", p.display()),
        }
    }
}

impl std::error::Error for DatasetError {}

impl Episode {
    /// Samples in the episode.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Reads `path` and replays it through a fresh graph stage of `window` steps.
    pub fn load(
        path: &Path,
        robot: RobotModel,
        window: usize,
        max_objects: usize,
        settings: GraphSettings,
    ) -> Result<Self, DatasetError> {
        let recording =
            Recording::open_reporting(path).map_err(|e| DatasetError::Recording(path.into(), e))?;
        let success = recording.metadata.get("success").is_some_and(|s| s == "true");
        let mut joint_states: Vec<JointState> = Vec::new();
        let mut priors_messages: Vec<PerceptionPriors> = Vec::new();
        let mut stage = GraphStage::new(window, max_objects, settings, robot);
        let mut episode = Self {
            path: path.into(),
            steps: Vec::new(),
            proprio: Vec::new(),
            measured_rad: Vec::new(),
            step_rad: Vec::new(),
            decision_rad: Vec::new(),
            gripper: Vec::new(),
            joint_states: Vec::new(),
            priors_index: Vec::new(),
            priors_messages: Vec::new(),
            success,
            instruction: String::new(),
        };
        // A recorder that joins running services first receives each topic's newest sample
        // from before it started (iceoryx2 history): the previous episode's last joint state,
        // priors, command and applied action. The episode starts at its own start command;
        // whatever was published before it is not part of it.
        let episode_start = recording.messages.iter().rev().find_map(|m| {
            m.decode::<TaskCommand>()
                .filter(|c| c.command == TaskCommandKind::Start.as_u32())
                .map(|c| (m.publish_time_ns, c))
        });
        let episode_start_ns = episode_start.map_or(0, |(t, _)| t);
        if let Some((_, command)) = episode_start {
            episode.instruction = String::from_utf8_lossy(command.instruction_bytes()).into_owned();
        }
        for message in recording
            .messages
            .iter()
            .filter(|m| m.publish_time_ns >= episode_start_ns)
        {
            match message.topic {
                Topic::JointState => {
                    if let Some(js) = message.decode::<JointState>() {
                        joint_states.push(js);
                    }
                }
                Topic::PerceptionPriors => {
                    if let Some(p) = message.decode::<PerceptionPriors>() {
                        priors_messages.push(p);
                    }
                }
                Topic::AppliedActions => {
                    let Some(applied) = message.decode::<ActionIncrements>() else {
                        continue;
                    };
                    let Some(state) = joint_states
                        .iter()
                        .rev()
                        .find(|s| s.sequence == applied.joint_state_sequence)
                    else {
                        continue;
                    };
                    let priors = priors_messages.len().checked_sub(1);
                    stage.push(state, priors.map(|i| &priors_messages[i]));
                    episode.steps.push(stage.window().step(0).clone());
                    episode.proprio.push(proprioception(state));
                    episode.measured_rad.push(state.position_rad);
                    episode.step_rad.push(applied.position_increment_rad[0]);
                    let samples = (applied.sample_count as usize).min(applied.position_increment_rad.len());
                    episode.decision_rad.push(if samples >= 2 {
                        applied.position_increment_rad[..samples].to_vec()
                    } else {
                        Vec::new()
                    });
                    episode.gripper.push(applied.gripper_command);
                    episode.joint_states.push(*state);
                    episode.priors_index.push(priors);
                }
                _ => {}
            }
        }
        if episode.steps.is_empty() {
            return Err(DatasetError::Incomplete(
                path.into(),
                "no applied_actions matching a recorded joint_state".into(),
            ));
        }
        episode.priors_messages = priors_messages;
        Ok(episode)
    }

    /// Labels step `k` of every chunk with the first step of the decision taken `k` periods
    /// later (the path the expert went on to follow, as LeRobot's ACT and Diffusion Policy
    /// are labelled) instead of the decision chunk of step `t`: drops the decision chunks, so
    /// [`label`](Self::label) takes the older recordings' branch.
    pub fn label_with_next_steps(&mut self) {
        self.decision_rad.iter_mut().for_each(Vec::clear);
    }

    /// The chunk label of sample `t` (`[horizon × 16]`, see the module docs).
    pub fn label(&self, t: usize, horizon: usize, out: &mut [f32]) {
        if let Some(chunk) = self.decision_rad.get(t).filter(|c| !c.is_empty()) {
            for k in 0..horizon {
                let row = &mut out[k * ACTION_DIMS..(k + 1) * ACTION_DIMS];
                for (j, value) in row[..JOINT_COUNT].iter_mut().enumerate() {
                    *value = chunk.get(k).map_or(0.0, |step| step[j] as f32);
                }
                for a in 0..ARM_COUNT {
                    row[JOINT_COUNT + a] = self.gripper[t][a] as f32;
                }
            }
            return;
        }
        let last = self.len() - 1;
        for k in 0..horizon {
            let row = &mut out[k * ACTION_DIMS..(k + 1) * ACTION_DIMS];
            let s = (t + k).min(last);
            for (j, value) in row[..JOINT_COUNT].iter_mut().enumerate() {
                *value = if t + k <= last {
                    self.step_rad[s][j] as f32
                } else {
                    0.0
                };
            }
            for a in 0..ARM_COUNT {
                row[JOINT_COUNT + a] = self.gripper[s][a] as f32;
            }
        }
    }
}

/// The episode files (`*.mcap`) of `dirs`, sorted by name.
pub fn episode_files(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, DatasetError> {
    let mut files = Vec::new();
    for dir in dirs {
        if dir.is_file() {
            files.push(dir.clone());
            continue;
        }
        let entries =
            std::fs::read_dir(dir).map_err(|e| DatasetError::Empty(format!("{}: {e}", dir.display())))?;
        for entry in entries.flatten() {
            let p = entry.path();
            if p.extension().is_some_and(|e| e == "mcap") {
                files.push(p);
            }
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(DatasetError::Empty(format!("no .mcap files in {dirs:?}")));
    }
    Ok(files)
}
