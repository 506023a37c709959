#!/usr/bin/env bash
# Reproduces the shipped TwoArmLift models (configs/models/README.md):
#  1. 200 scripted demonstrations with perturbations (seeds 0..199)          → data/lift
#  2. round 0: DGV and MLP-BC trained on them      → configs/models/dgv_lift_round0, dgv_lift_mlp_bc
#  3. DAgger round 1: the round-0 model drives (half of the steps the expert),
#     a shadow expert labels every state (seeds 1000..1074, 2000..2074)       → data/lift_dagger_{a,b}
#  4. the shipped DGV model, trained on demonstrations + DAgger data → configs/models/dgv_lift
# Every step is resumable (recordings skip finished episodes). With --ablations the paper's
# four ablations are trained on the same data.
# With --task handover (configs/handover.toml: the Handover layout's URDF): 200 TwoArmHandover
# demonstrations (data/handover); on them DGV round 0 and MLP-BC
# (configs/models/dgv_handover_round0, dgv_handover_mlp_bc); a DAgger round with round 0
# driving (seeds 1000..1033, 2000..2033, 3000..3033 → data/handover_dagger_{a,b,c}); the shipped
# configs/models/dgv_handover on all of it; --ablations adds the ablation table's models on
# that data (the four ablations and the full model, 20 epochs each → configs/models/ablation/).
#
# With --task peg-in-hole (configs/peg_in_hole.toml) or --task transport (configs/transport.toml):
# the same steps for TwoArmPegInHole or TwoArmTransport (demonstrations without perturbation; no
# ablations).
#
# With --task lift-state: the state-only Lift learner and its DAgger round (the demo's model,
# configs/models/dgv_lift_state). With --task lift-offset: that recipe with the grasp nodes'
# offset features (configs/models/dgv_lift_offset*). With --task handover-state: the
# state-only recipe on TwoArmHandover (data/handover, configs/models/dgv_handover_state*).
#
# With --task lift-decision: the learner on the decision labels (docs/labels.md) with the hand
# geometry and the Bernoulli gripper (configs/models/README.md, "Decision labels"): round 0 on
# data/lift, a DAgger round with it driving (seeds 1000..1049, 2000..2049 →
# data/lift_dagger_g_{a,b}), round 1 on all of it, into results/lift_decision/ (measured, not
# shipped). The other recipes record data/lift as well: since the decision labels, they no
# longer reproduce the models shipped before them.
#
# With --task lift-long: the same inputs trained ten times longer (configs/models/README.md,
# "The decision-label chain"): MLP-BC round 0 (600 epochs), DGV state only (400) and DGV full
# without joint velocities (150) on data/lift, a DAgger round with MLP-BC driving (seeds
# 1000..1049, 2000..2049 → data/lift_dagger_m_{a,b}), MLP-BC round 1 on all of it, and the
# full DGV with object slots (150) on data/lift, into results/lift_long/ (measured, not shipped).
#
# With --task lerobot-{act,dp}-{lift,handover}: the LeRobot baselines (configs/models/README.md,
# "LeRobot baselines"): data/lift or data/handover exported as a LeRobot dataset
# (results/lerobot/{lift,handover}_ds), then ACT or Diffusion Policy trained on it with
# lerobot-train on the CPU, sized for 2 cores, into results/lerobot/{act,dp}_{lift,handover}
# (`--steps N` overrides the steps; the policy is checkpoints/last/pretrained_model there).
#
# With --task handover-full: on the current Handover demonstrations (data/handover), round 0,
# the full DGV with object slots (configs/models/dgv_handover_full) and MLP-BC
# (results/handover_full/).
#
# With --task lift-full: the demo's model, configs/models/dgv_lift_full (the full DGV with object
# slots, round 0, one DAgger round with it driving into data/lift_dagger_os_{a,b}, round 1).
#   bash tools/train-models.sh [--task lift|lift-full|lift-state|lift-offset|lift-decision|lift-long|lerobot-act-lift|lerobot-dp-lift|lerobot-act-handover|lerobot-dp-handover|handover|handover-full|handover-state|peg-in-hole|transport] [--ablations] [--epochs N] [--steps N]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
ablations=0
epochs=60
task=lift
steps=
while [ $# -gt 0 ]; do
  case "$1" in
    --ablations) ablations=1 ;;
    --task) task=$2; shift ;;
    --epochs) epochs=$2; shift ;;
    --steps) steps=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
bash tools/setup-python.sh
cargo build --release --quiet -p dgvd -p dgv-tools
py=.venv/bin/python
case "$task" in
  lerobot-act-*|lerobot-dp-*)
    bash tools/setup-lerobot.sh
    name=${task#lerobot-}   # act-lift
    policy=${name%%-*}      # act | dp
    demos=${name#*-}        # lift | handover
    case "$demos" in
      lift) sim_task=TwoArmLift urdf=configs/robots/dual_panda.urdf ;;
      handover) sim_task=TwoArmHandover urdf=configs/robots/dual_panda_handover.urdf ;;
      *) echo "--task lerobot-{act,dp}-{lift,handover}" >&2; exit 2 ;;
    esac
    $py tools/python/record_demos.py --task "$sim_task" --episodes 200 --out "data/$demos"
    ds="results/lerobot/${demos}_ds"
    [ -d "$ds" ] || target/release/dgv export --lerobot "data/$demos" "$ds" --urdf "$urdf"
    common=(--dataset.repo_id="local/${demos}_ds" --dataset.root="$ds" --policy.device=cpu --policy.push_to_hub=false
            --wandb.enable=false --num_workers=0 --eval_freq=0 --log_freq=200 --batch_size=64 --seed=1
            --output_dir="results/lerobot/${policy}_${demos}")
    if [ "$policy" = act ]; then
      # ACT at a quarter of its width (256 → 128 … ), 1 s chunks executed half open loop.
      OMP_NUM_THREADS=1 .venv-lerobot/bin/lerobot-train "${common[@]}" --policy.type=act --policy.dim_model=128 \
        --policy.n_heads=4 --policy.dim_feedforward=512 --policy.n_encoder_layers=2 --policy.n_vae_encoder_layers=2 \
        --policy.chunk_size=20 --policy.n_action_steps=10 --policy.optimizer_lr=1e-4 --steps="${steps:-10000}" \
        --save_freq=2500
    else
      # Diffusion Policy's U-Net at 128/256/512 (the low-dim recipe's is 256/512/1024), DDIM with 10 steps at inference.
      OMP_NUM_THREADS=1 .venv-lerobot/bin/lerobot-train "${common[@]}" --policy.type=diffusion \
        --policy.down_dims='[128,256,512]' --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10 \
        --steps="${steps:-6000}" --save_freq=2000
    fi
    exit 0 ;;
esac
if [ "$task" = handover ]; then
  $py tools/python/record_demos.py --task TwoArmHandover --episodes 200 --out data/handover
  cfg=(--config configs/handover.toml)
  round0=configs/models/dgv_handover_round0.safetensors
  target/release/dgv train data/handover "${cfg[@]}" --epochs 40 --patience 8 --seed 1 --out "$round0"
  target/release/dgv train data/handover "${cfg[@]}" --variant mlp-bc --hidden 128 --epochs "$epochs" --patience 10 \
    --seed 1 --out configs/models/dgv_handover_mlp_bc.safetensors
  # DAgger round 1: round 0 drives, the expert executes half of the steps and labels all.
  for part in a:1000 b:2000 c:3000; do
    $py tools/python/record_demos.py --task TwoArmHandover --model "$round0" --mix 0.5 --first-seed "${part#*:}" \
      --episodes 34 --out "data/handover_dagger_${part%%:*}" &
  done
  wait
  data=(data/handover data/handover_dagger_a data/handover_dagger_b data/handover_dagger_c)
  target/release/dgv train "${data[@]}" "${cfg[@]}" --include-failures --epochs 40 --patience 8 \
    --seed 1 --out configs/models/dgv_handover.safetensors
  if [ $ablations = 1 ]; then
    # The ablation table's models: each variant and the full model with the same budget
    # (20 epochs, seed 1) on the same data → configs/models/ablation/.
    mkdir -p configs/models/ablation
    for v in full no-stg no-dsg no-joc no-da; do
      target/release/dgv train "${data[@]}" "${cfg[@]}" --include-failures --variant "$v" --epochs 20 --patience 8 \
        --seed 1 --out "configs/models/ablation/dgv_handover_${v//-/_}.safetensors"
    done
  fi
  exit 0
fi
# A task without a target displacement (TwoArmPegInHole: the peg and the plate are fixed to the
# hands; TwoArmTransport: its parts sit in bins): 200 demonstrations → data/<stem>; DGV round 0
# and MLP-BC; a DAgger round with round 0 driving (seeds 1000..1049, 2000..2049); the DGV model
# on all of it → configs/models/dgv_<stem>.
unperturbed_task() {
  local robosuite_task=$1 stem=$2
  local cfg=(--config "configs/$3")
  local round0="configs/models/dgv_${stem}_round0.safetensors"
  $py tools/python/record_demos.py --task "$robosuite_task" --episodes 200 --out "data/$stem"
  target/release/dgv train "data/$stem" "${cfg[@]}" --epochs 40 --patience 8 --seed 1 --out "$round0"
  target/release/dgv train "data/$stem" "${cfg[@]}" --variant mlp-bc --hidden 128 --epochs "$epochs" \
    --patience 10 --seed 1 --out "configs/models/dgv_${stem}_mlp_bc.safetensors"
  for part in a:1000 b:2000; do
    $py tools/python/record_demos.py --task "$robosuite_task" --model "$round0" --mix 0.5 --first-seed "${part#*:}" \
      --episodes 50 --out "data/${stem}_dagger_${part%%:*}" &
  done
  wait
  target/release/dgv train "data/$stem" "data/${stem}_dagger_a" "data/${stem}_dagger_b" "${cfg[@]}" \
    --include-failures --epochs 40 --patience 8 --seed 1 --out "configs/models/dgv_${stem}.safetensors"
}
if [ "$task" = peg-in-hole ]; then
  unperturbed_task TwoArmPegInHole peg_in_hole peg_in_hole.toml
  exit 0
fi
if [ "$task" = transport ]; then
  unperturbed_task TwoArmTransport transport transport.toml
  exit 0
fi
# The state-only learner (configs/models/README.md, "Shipped models": `dgv_lift_state`): no temporal
# attention, joint velocities zeroed, so it cannot copy its own motion. 200 demonstrations →
# data/<stem>; round 0 → configs/models/<model>_round0; a DAgger round with it driving (the
# expert executes half of the steps and labels all; seeds 1000..1049, 2000..2049 →
# data/<stem>_dagger_<tag>_{a,b}) → configs/models/<model>; the MLP-BC baseline with the same
# inputs and data → configs/models/<model>_mlp_bc. The flags after the tag go to every training.
state_recipe() {
  local robosuite_task=$1 stem=$2 model=$3 tag=$4
  shift 4
  local common=("$@" --no-joint-velocity --patience 10 --seed 1)
  local m0="configs/models/${model}_round0.safetensors"
  $py tools/python/record_demos.py --task "$robosuite_task" --episodes 200 --out "data/$stem"
  target/release/dgv train "data/$stem" --variant no-stg "${common[@]}" --epochs 60 --out "$m0"
  for part in a:1000 b:2000; do
    $py tools/python/record_demos.py --task "$robosuite_task" --model "$m0" --mix 0.5 --first-seed "${part#*:}" \
      --episodes 50 --out "data/${stem}_dagger_${tag}_${part%%:*}" &
  done
  wait
  local data=("data/$stem" "data/${stem}_dagger_${tag}_a" "data/${stem}_dagger_${tag}_b")
  target/release/dgv train "${data[@]}" --include-failures --variant no-stg "${common[@]}" --epochs 80 \
    --out "configs/models/${model}.safetensors"
  target/release/dgv train "${data[@]}" --include-failures --variant mlp-bc --hidden 128 "${common[@]}" --epochs 60 \
    --out "configs/models/${model}_mlp_bc.safetensors"
}
if [ "$task" = lift-state ]; then
  state_recipe TwoArmLift lift dgv_lift_state m   # the demo's model
  exit 0
fi
if [ "$task" = lift-offset ]; then
  # With the grasp nodes' offset features: each hand's horizontal distance and height to the
  # nearest graspable object.
  state_recipe TwoArmLift lift dgv_lift_offset o --grasp-offset
  exit 0
fi
if [ "$task" = handover-state ]; then
  state_recipe TwoArmHandover handover dgv_handover_state m --config configs/handover.toml
  exit 0
fi
if [ "$task" = lift-decision ]; then
  out=results/lift_decision
  mkdir -p "$out"
  flags=(--variant no-stg --no-joint-velocity --hand-geometry --bernoulli-gripper --seed 1)
  $py tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift
  target/release/dgv train data/lift "${flags[@]}" --epochs 60 --patience 10 --out "$out/round0.safetensors"
  for part in a:1000 b:2000; do
    $py tools/python/record_demos.py --task TwoArmLift --model "$out/round0.safetensors" --mix 0.5 --first-seed "${part#*:}" \
      --episodes 50 --out "data/lift_dagger_g_${part%%:*}" &
  done
  wait
  target/release/dgv train data/lift data/lift_dagger_g_a data/lift_dagger_g_b --include-failures "${flags[@]}" --epochs 100 \
    --lr-schedule cosine --batch-episodes 2 --patience 100 --out "$out/round1.safetensors"
  exit 0
fi
if [ "$task" = lift-full ]; then
  # The demo's model: the full DGV with object slots, round 0 on the demonstrations, one DAgger
  # round (round 0 driving, mix 0.5), round 1 on all of it.
  common=(--variant full --epochs 150 --patience 150 --no-joint-velocity --hand-geometry --bernoulli-gripper
          --modes 1 --lr-schedule cosine --seed 1 --object-slots)
  mkdir -p results/lift_full
  $py tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift
  target/release/dgv train data/lift "${common[@]}" --out results/lift_full/round0.safetensors
  for part in a:1000 b:2000; do
    $py tools/python/record_demos.py --task TwoArmLift --model results/lift_full/round0.safetensors --mix 0.5 \
      --first-seed "${part#*:}" --episodes 50 --out "data/lift_dagger_os_${part%%:*}" &
  done
  wait
  target/release/dgv train data/lift data/lift_dagger_os_a data/lift_dagger_os_b --include-failures "${common[@]}" \
    --out configs/models/dgv_lift_full.safetensors
  exit 0
fi
if [ "$task" = handover-full ]; then
  # TwoArmHandover on the current demonstrations (each arm's handle half in the priors): the
  # full DGV with object slots (the shipped dgv_handover_full) and MLP-BC, round 0.
  out=results/handover_full
  mkdir -p "$out"
  common=(--config configs/handover.toml --no-joint-velocity --hand-geometry --bernoulli-gripper --modes 1
          --lr-schedule cosine --seed 1)
  for part in 0 100; do
    $py tools/python/record_demos.py --task TwoArmHandover --episodes 100 --first-seed $part --out data/handover &
  done
  wait
  target/release/dgv train data/handover --variant mlp-bc --hidden 128 --epochs 600 --patience 600 "${common[@]}" \
    --out "$out/mlp_round0.safetensors" &
  target/release/dgv train data/handover --variant full --epochs 150 --patience 150 --object-slots "${common[@]}" \
    --out configs/models/dgv_handover_full.safetensors &
  wait
  exit 0
fi
if [ "$task" = lift-long ]; then
  out=results/lift_long
  mkdir -p "$out"
  common=(--no-joint-velocity --hand-geometry --bernoulli-gripper --modes 1 --lr-schedule cosine --seed 1)
  mlp=(--variant mlp-bc --hidden 128 --epochs 600 --patience 600 "${common[@]}")
  $py tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift
  target/release/dgv train data/lift "${mlp[@]}" --out "$out/mlp_round0.safetensors"
  target/release/dgv train data/lift --variant no-stg --epochs 400 --patience 400 "${common[@]}" \
    --out "$out/dgv_state_round0.safetensors" &
  target/release/dgv train data/lift --variant full --epochs 150 --patience 150 "${common[@]}" \
    --out "$out/dgv_full_round0.safetensors" &
  wait
  for part in a:1000 b:2000; do
    $py tools/python/record_demos.py --task TwoArmLift --model "$out/mlp_round0.safetensors" --mix 0.5 --first-seed "${part#*:}" \
      --episodes 50 --out "data/lift_dagger_m_${part%%:*}" &
  done
  wait
  target/release/dgv train data/lift data/lift_dagger_m_a data/lift_dagger_m_b --include-failures "${mlp[@]}" \
    --out "$out/mlp_round1.safetensors"
  target/release/dgv train data/lift --variant full --epochs 150 --patience 150 "${common[@]}" --object-slots \
    --out "$out/dgv_full_slots_round0.safetensors"
  exit 0
fi
[ "$task" = lift ] || { echo "--task: lift, lift-full, lift-state, lift-offset, lift-decision, lift-long, handover, handover-state, peg-in-hole or transport" >&2; exit 2; }
$py tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift
round0=configs/models/dgv_lift_round0.safetensors
target/release/dgv train data/lift --epochs "$epochs" --patience 10 --seed 1 --out "$round0"
target/release/dgv train data/lift --variant mlp-bc --hidden 128 --epochs "$epochs" --patience 10 --seed 1 \
  --out configs/models/dgv_lift_mlp_bc.safetensors
$py tools/python/record_demos.py --model "$round0" --mix 0.5 --first-seed 1000 --episodes 75 --out data/lift_dagger_a &
$py tools/python/record_demos.py --model "$round0" --mix 0.5 --first-seed 2000 --episodes 75 --out data/lift_dagger_b
wait
data=(data/lift data/lift_dagger_a data/lift_dagger_b)
variants=(full)
if [ $ablations = 1 ]; then variants+=(no-stg no-dsg no-joc no-da); fi
for v in "${variants[@]}"; do
  name=dgv_lift
  [ "$v" != full ] && name="dgv_lift_${v//-/_}"
  target/release/dgv train "${data[@]}" --include-failures --variant "$v" --epochs 45 --patience 8 --seed 1 \
    --out "configs/models/$name.safetensors"
done
