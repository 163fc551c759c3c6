"""ssm_imitation: imitation learning from bilateral teleoperation with motion encoders.

`import ssm_imitation` stays light (no simulator): the encoders and `load_policy` are here;
`import ssm_imitation.envs` registers the CRANE-X7, its gripper, the BILATERAL controller and the
task environments with robosuite.
"""

from __future__ import annotations

__version__ = "0.1.0"


def load_policy(path):
    """Load a trained encoder (step mode, eval) from a run folder or a checkpoint file."""
    from ssm_imitation.policy.checkpoint import load_policy as _load

    return _load(path)


__all__ = ["load_policy", "__version__"]
