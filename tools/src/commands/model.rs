//! `dgv model`: Model files: info, init.

use super::Error;

use std::path::PathBuf;

use clap::Subcommand;

/// `dgv model …`
#[derive(Subcommand, Debug)]
pub enum ModelAction {
    /// Print a model file's dimensions and variant (after the same checks dgvd runs).
    Info {
        /// The safetensors file.
        file: PathBuf,
    },
    /// Open-loop agreement with recorded episodes, through the runtime planner.
    #[cfg(feature = "train")]
    Eval {
        /// The safetensors file.
        file: PathBuf,
        /// Episode files (.mcap) or directories of them.
        #[arg(required = true)]
        data: Vec<PathBuf>,
        /// Config (graph settings, URDF); the embedded default when absent.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Write random (untrained) weights: for smoke tests of the planning path, never a robot.
    Init {
        /// Output file.
        #[arg(long)]
        out: PathBuf,
        /// Hidden width D.
        #[arg(long, default_value_t = 64)]
        hidden: usize,
        /// Chunk length H.
        #[arg(long, default_value_t = 8)]
        horizon: usize,
        /// GMM modes M.
        #[arg(long, default_value_t = 5)]
        modes: usize,
        /// Window W of the lag table.
        #[arg(long, default_value_t = 16)]
        window: usize,
        /// Std of the action normalization: the scale of the random increments (rad).
        #[arg(long, default_value_t = 0.002)]
        action_std: f32,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}
/// The arguments of `dgv model`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub action: ModelAction,
}

pub fn exec(args: Args) -> Result<(), Error> {
    model(args.action)
}

fn model(action: ModelAction) -> Result<(), Error> {
    use dgv_core::dgv::model::{Architecture, ModelSpec, ModelWeights};
    match action {
        ModelAction::Info { file } => {
            let w = ModelWeights::load(&file)?;
            println!("{}: {:?}", file.display(), w.spec);
            Ok(())
        }
        #[cfg(feature = "train")]
        ModelAction::Eval { file, data, config } => {
            use dgv_tools::train::{evaluate_open_loop, load_episodes};
            let weights = ModelWeights::load(&file)?;
            let config = match &config {
                Some(path) => dgv_core::config::Config::from_file(path)?,
                None => dgv_core::config::Config::embedded_default()?,
            };
            let episodes = load_episodes(&data, &config, &weights.spec, true)?;
            let r = evaluate_open_loop(&weights, &episodes, &config)?;
            println!(
                "{}: {} episodes, {} samples: joint increment R² {:.3}, cosine {:.3}, gripper agreement {:.3}",
                file.display(),
                episodes.len(),
                r.samples,
                r.joint_r2,
                r.joint_cosine,
                r.gripper_agreement
            );
            println!(
                "  per arm: cosine {:.3} / {:.3}, speed |predicted| / |label| (median, moving steps) {:.3} / {:.3}",
                r.arm_cosine[0], r.arm_cosine[1], r.arm_speed_ratio[0], r.arm_speed_ratio[1]
            );
            let tenths: Vec<String> = r.cosine_by_tenth.iter().map(|c| format!("{c:.2}")).collect();
            println!("  cosine by tenth of the episode: {}", tenths.join(" "));
            println!(
                "  copycat baseline (each step predicted by the previous step's label): R² {:.3}, cosine {:.3}",
                r.previous_step_r2, r.previous_step_cosine
            );
            Ok(())
        }
        ModelAction::Init {
            out,
            hidden,
            horizon,
            modes,
            window,
            action_std,
            seed,
        } => {
            let spec = ModelSpec {
                architecture: Architecture::Dgv,
                hidden,
                layers: 2,
                window,
                modes,
                horizon,
                decoder_hidden: 4 * hidden,
                temporal: true,
                local_update: true,
                joint_object_edges: true,
                joint_velocity: true,
                grasp_offset: false,
                hand_geometry: false,
                bernoulli_gripper: false,
                readout_layers: 0,
                object_slots: false,
            };
            let mut w = ModelWeights::random(spec, seed);
            w.get_mut("norm.action.std").fill(action_std);
            w.save(&out)?;
            println!("wrote untrained random weights to {} ({spec:?})", out.display());
            Ok(())
        }
    }
}
