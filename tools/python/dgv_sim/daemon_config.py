"""The dgvd config the Python tools start the daemon with: namespace, model (or proposals),
robot URDF, the task's safety margins and extra `[model]` settings. The model's ablation
switches are not repeated: dgvd takes them from the model file's metadata."""


def dgvd_config(namespace, model, urdf, safety=None, model_settings=None, inputs=None):
    """TOML text merged over dgvd's embedded default: `urdf` is an absolute path, `safety` the
    task's `[safety]` keys (`dgv_sim.env.safety_config`), `model_settings` more `[model]` keys
    (for example `sampling_seed`), `inputs` `[inputs]` keys. Without a `model` dgvd executes the
    proposals on `<namespace>/action_proposal` (the scripted experts, any outside policy)
    through its safety filter and ruckig."""
    tail = f'[robot]\nurdf = "{urdf}"\n'
    if inputs:
        tail += "[inputs]\n" + "".join(f"{k} = {float(v)!r}\n" for k, v in inputs.items())
    if safety:
        tail += "[safety]\n" + "".join(f"{k} = {float(v)!r}\n" for k, v in safety.items())
    if model is None:
        return f'[daemon]\nnamespace = "{namespace}"\n[planner]\nsource = "proposal"\n' + tail
    switches = "".join(f"{k} = {v!r}\n" for k, v in (model_settings or {}).items())
    return f'[daemon]\nnamespace = "{namespace}"\n[model]\npath = "{model}"\n{switches}' + tail
