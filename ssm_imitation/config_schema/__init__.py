"""One validation pass over the whole resolved config, before any stage runs.

    validate_config(cfg, choices)   # the config as plain data, or InvalidConfig
    config_problems(cfg, choices)   # the problems as lines ([] when the config can run)

Every config group has a typed schema (`groups.py`; pydantic, strict: a string is never read as
a number, a number never as a bool, and numbers must be finite) with the range of each key. A
problem is one line naming the key, its value and what is allowed, e.g.
`train.lr='abc': must be a number > 0`; the apps print the lines and exit with code 2 before any
stage starts. Rules that span groups (`@rule` in `groups.py`) run only on groups that passed
their own schema, and a key whose value is interpolated from a bad key (such as
`task.max_steps` from `task.control_period`) is not reported a second time (`check.py`).

Unknown keys are errors, at every level: a typo such as `+train.epoch=5` would otherwise be
ignored silently, and a key that nothing reads is a config that does not say what runs. So every
key a config file or a command line sets is declared once, in `groups.py`: one field per key,
one class and one `GROUPS` entry per config group, one argument class and one `ENCODERS` entry
per encoder (`ENCODERS` is also the checkpoint loader's allow-list of the classes it builds,
`ssm_imitation.train.checkpoint`).
"""

from ssm_imitation.config_schema.base import InvalidConfig, Problem, default_choice
from ssm_imitation.config_schema.check import check_encoder, config_problems, describe, validate_config
from ssm_imitation.config_schema.groups import ENCODERS, GROUPS, STAGES

__all__ = ["ENCODERS", "GROUPS", "STAGES", "InvalidConfig", "Problem", "check_encoder", "config_problems",
           "default_choice", "describe", "validate_config"]
