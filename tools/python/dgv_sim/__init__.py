"""dgv's robosuite side: environments with joint-position control, the perception emulator,
scripted experts, perturbations, and the shared-memory bridge to dgvd."""
