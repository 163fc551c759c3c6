"""`import ssm_imitation` stays light; the encoders come without the simulator."""

import subprocess
import sys


def _loaded_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(m for m in ('robosuite', 'mujoco', 'torch') if m in sys.modules)))"
    return set(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split())


def test_package_import_loads_no_simulator_and_no_torch():
    assert _loaded_after("import ssm_imitation") == set()


def test_encoders_load_without_robosuite():
    assert "robosuite" not in _loaded_after("import ssm_imitation.models")


def test_envs_register_the_robot_controller_and_tasks():
    code = ("import ssm_imitation.envs, robosuite; from robosuite.environments.base import REGISTERED_ENVS; "
            "from robosuite.robots import ROBOT_CLASS_MAPPING; "
            "print('CraneX7' in ROBOT_CLASS_MAPPING, all(t in REGISTERED_ENVS for t in "
            "('UpDownRepetitive', 'UpDownTwice', 'CupPlacing', 'CaseLoading')))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    assert out == ["True", "True"]
