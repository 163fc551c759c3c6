"""Every TensorDict key name and signal constant of the project, in one place.

The layout (docs/demonstrations.md): a demonstration set is one flat TensorDict (all steps of all
episodes concatenated), each step holding the follower and leader responses of the 8 axes.
"""

from __future__ import annotations

N_AXES = 8  # joints 1-7 and gripper finger A
SIGNALS = ("pos", "vel", "torque")  # rad, rad/s, N*m

EPISODE = "episode"  # [] int64, episode index
TIME = "time"  # [1] float, seconds since episode start
FOLLOWER = "follower"
LEADER = "leader"
POS, VEL, TORQUE = SIGNALS
OBJECTS = "objects"  # ("objects", name): [7] pose, pos (m) + quaternion (w, x, y, z)
PIXELS = "pixels"  # ("pixels", camera): [H, W, 3] uint8 camera image (TorchRL env with use_camera_obs)

OBSERVATION = "observation"  # [16] model input: follower signals named by config (default pos, torque)
ACTION = "action"  # [16] model output: leader pos (rad) and torque (N*m), `horizon` steps ahead
ACTION_CHUNK = "action_chunk"  # [chunk, 16] the leader over the next `chunk` periods (row 0 = ACTION), chunked prediction
ACTION_SIGNALS = (POS, TORQUE)  # ACTION = cat of the leader's signals in this order (8 + 8)
SIM_STATE = "sim_state"  # [1 + nq + nv] float64 MuJoCo state of the follower's scene (time, qpos, qvel), robosuite's sim.get_state().flatten()
IS_INIT = "is_init"  # [1] bool, first step of an episode (TorchRL's InitTracker key)
NEXT = "next"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
REWARD = "reward"

# Recurrent state keys (per batch element); the encoder writes ("next", key).
MAMBA_SSM = "recurrent_state_ssm"  # [n_blocks, d_inner, d_state]; ("next", it) in sequence mode = the h trace
MAMBA_CONV = "recurrent_state_conv"  # [n_blocks, d_inner, d_conv - 1]
LSTM_H = "recurrent_state_h"  # [num_layers, hidden]
LSTM_C = "recurrent_state_c"  # [num_layers, hidden]
TRANSFORMER_CONTEXT = "recurrent_state_context"  # [capacity, 16] last inputs, oldest first
TRANSFORMER_FILL = "recurrent_state_fill"  # [1] int64, how many context rows are filled
REPLAY_STEP = "recurrent_state_step"  # [1] int64, control periods since the episode start (calibration baselines)
FEATURES = "features"  # an encoder's hidden features inside its own tensordict (LSTM output before the head)
LPF_STATE = "recurrent_state_lpf"  # [16] low-pass filtered action of the previous step (evaluate.lpf_tau)
ENSEMBLE_STATE = "recurrent_state_ensemble"  # [chunk - 1, 16] weighted mean of the earlier chunks' commands for the next periods
ENSEMBLE_COUNT = "recurrent_state_ensemble_count"  # [1] int64, periods since the episode started (capped at chunk - 1)


# Why a trial failed (the task envs detect them, the closed-loop evaluation tallies them), in this order.
LINK_LOST = "link_lost"  # evaluate.link=udp: evaluate.link_max_misses consecutive late replies stopped the trial
FAILURE_KINDS = ("dropped", "tipped", "outside", "not_released", "timeout", "saturation", LINK_LOST)


def signal_key(side: str, signal: str) -> tuple[str, str]:
    """Nested key of one recorded signal, e.g. ("follower", "torque")."""
    if side not in (FOLLOWER, LEADER) or signal not in SIGNALS:
        raise KeyError(f"unknown signal {side!r}/{signal!r}; sides {FOLLOWER, LEADER}, signals {SIGNALS}")
    return (side, signal)
