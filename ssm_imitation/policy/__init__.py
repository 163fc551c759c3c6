"""What executes on the robot: an encoder, the temporal ensembling of its chunks (chunked
prediction), an optional low-pass filter, and the timing around them.

    policy = make_policy(load_policy(run), lpf_tau_s=0.3, period_s=0.1)
    env = TransformedEnv(base_env, Compose(InitTracker(), policy_primers(policy)))
    env.rollout(200, policy)

The closed-loop evaluation, the learning server and the calibration baselines all run this.
"""

from ssm_imitation.policy.ensemble import TemporalEnsemble
from ssm_imitation.policy.executed import ExecutedPolicy, execution_period, make_policy, policy_primers
from ssm_imitation.policy.lpf import LowPassFilter

__all__ = ["ExecutedPolicy", "LowPassFilter", "TemporalEnsemble", "execution_period", "make_policy", "policy_primers"]
