"""The dgvd config the Python tools start the daemon with: namespace, model (or proposals),
robot URDF, and the model's ablation switches (dgvd refuses a config whose `[model]` switches
differ from the model's metadata)."""
import json
import struct

ABLATION_SWITCHES = ("temporal", "local_update", "joint_object_edges", "joint_velocity", "grasp_offset")


def model_switches(model):
    """The ablation switches a model was trained with (its safetensors metadata `dgv.<switch>`),
    as dgvd's `[model]` keys and TOML values."""
    with open(model, "rb") as f:
        (length,) = struct.unpack("<Q", f.read(8))
        metadata = json.loads(f.read(length)).get("__metadata__", {})
    return {k: metadata[f"dgv.{k}"] for k in ABLATION_SWITCHES if f"dgv.{k}" in metadata}


def dgvd_config(namespace, model, urdf, safety=None, model_settings=None):
    """TOML text merged over dgvd's embedded default: `urdf` is an absolute path, `safety` the
    task's `[safety]` keys (`dgv_sim.env.safety_config`), `model_settings` more `[model]` keys
    (for example `sampling_seed`). Without a `model` dgvd executes the
    proposals on `<namespace>/action_proposal` (the scripted experts, any outside policy)
    through its safety filter and ruckig."""
    tail = f'[robot]\nurdf = "{urdf}"\n'
    if safety:
        tail += "[safety]\n" + "".join(f"{k} = {float(v)!r}\n" for k, v in safety.items())
    if model is None:
        return f'[daemon]\nnamespace = "{namespace}"\n[planner]\nsource = "proposal"\n' + tail
    switches = "".join(f"{k} = {v}\n" for k, v in model_switches(model).items())
    switches += "".join(f"{k} = {v!r}\n" for k, v in (model_settings or {}).items())
    return f'[daemon]\nnamespace = "{namespace}"\n[model]\npath = "{model}"\n{switches}' + tail
