"""Per-trial scene variation: seeded draws, ranges checked, applied to the model at reset."""

from __future__ import annotations

import numpy as np
import pytest

from ssm_imitation.config import compose
from ssm_imitation.envs import make_env
from ssm_imitation.envs.scene import Scene, sample_scene, scene_ranges
from ssm_imitation.evaluate.online import scene_fields


def test_a_scene_is_reproducible_from_its_seed():
    cfg = compose(["task=case_loading"]).task.scene
    a = sample_scene(cfg, np.random.default_rng(7))
    assert a == sample_scene(cfg, np.random.default_rng(7))
    assert a != sample_scene(cfg, np.random.default_rng(8))
    r = scene_ranges(cfg)
    assert all(abs(o) <= h for o, h in zip(a.object_offset, r["object_offset_m"]))
    assert r["target_height_m"][0] <= a.target_height <= r["target_height_m"][1]


def test_the_misalignment_is_the_targets_offset_from_the_carried_object():
    """The box 12 mm along its length one way and the case 8 mm the other: the box arrives 20 mm
    from the case's centre; offsets that move both alike leave it aligned; the larger axis counts."""
    scene = Scene((0.012, 0.002), (-0.008, 0.0), 0.0, 1.0, 1.0)
    assert scene.misalignment() == pytest.approx(0.020)
    assert Scene((0.01, -0.03), (0.01, -0.03), 0.0, 1.0, 1.0).misalignment() == 0.0
    assert Scene((0.0, 0.0), (0.004, -0.05), 0.0, 1.0, 1.0).misalignment() == pytest.approx(0.05)
    fields = scene_fields(scene.as_dict())  # the trial record's field, in mm
    assert fields["misalignment_mm"] == pytest.approx(20.0) and fields["target_dx_mm"] == pytest.approx(-8.0)
    assert scene_fields(None)["misalignment_mm"] is None


@pytest.mark.parametrize("task", ["cup_placing", "case_loading"])
def test_the_env_applies_the_scene_of_its_seed(task):
    """Same seed, same scene in the model (target place, object place, mass, friction), also after
    other trials in the same env; the fixed scene moves nothing but the 5 mm placement."""
    cfg = compose([f"task={task}"])
    env = make_env(cfg.task, cfg.bilateral, seed=0)

    def trial(seed):
        env.reset(seed=seed)
        body = env.sim.model.body_name2id(env.item.root_body)
        return (env.scene, env.target_origin.copy(), env.item_pose().copy(), float(env.sim.model.body_mass[body]),
                env.sim.model.geom_friction[sorted(env._item_geoms), 0].copy())

    first = trial(11)
    trial(12)
    again = trial(11)
    assert first[0] == again[0]
    for x, y in zip(first[1:], again[1:]):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(first[1], trial(12)[1])  # another seed moves the target
    scene = first[0]
    nominal_target = env.world(cfg.task["case_pos" if task == "case_loading" else "target_pos"])
    np.testing.assert_allclose(first[1], nominal_target + [*scene.target_offset, scene.target_height], atol=1e-9)
    np.testing.assert_allclose(first[2][:2], env.anchors()["box" if task == "case_loading" else "cup"][:2]
                               + np.array(scene.object_offset), atol=1e-9)

    fixed = compose([f"task={task}", "scene=fixed"])
    env = make_env(fixed.task, fixed.bilateral, seed=0)
    env.reset(seed=11)
    assert env.scene.target_offset == (0.0, 0.0) and env.scene.mass_scale == 1.0
    assert np.linalg.norm(env.item_pose()[:2] - env.anchors()["box" if task == "case_loading" else "cup"][:2]) <= 0.005


def test_bad_scene_ranges_are_named():
    with pytest.raises(ValueError, match="unknown scene keys"):
        scene_ranges({"object_offset": [0.0, 0.0]})
    with pytest.raises(ValueError, match="half-range"):
        scene_ranges({"object_offset_m": [-0.01, 0.0]})
    with pytest.raises(ValueError, match="lo <= hi"):
        scene_ranges({"mass_scale": [2.0, 1.0]})
    with pytest.raises(ValueError, match="scene.target_height_m must be >= 0"):
        scene_ranges({"target_height_m": [-0.01, 0.0]})
