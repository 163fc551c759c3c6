"""The collection app: `python -m ssm_imitation.collect task=cup_placing [collect.n_demos=4] [seed=1]`.

Collects (or resumes, or finds cached) the demonstration set of the composed `task`, `collect` and
`bilateral` configs by teleoperation with the simulated operator (`ssm_imitation.teleop`) and
prints its folder (`data.root`/<task>-<hash>).
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering (stills); read when mujoco is first imported


def _main() -> None:
    import hydra
    from omegaconf import DictConfig

    from ssm_imitation.config import conf_dir
    from ssm_imitation.data import demo_folder
    from ssm_imitation.teleop.collection import collect

    @hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
    def main(cfg: DictConfig) -> None:
        folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
        print(collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed)))

    if not any(a.startswith("hydra.run.dir=") for a in sys.argv[1:]):  # the app's run dir names a model
        sys.argv.append("hydra.run.dir=outputs/collect/${task.name}/${now:%Y-%m-%d_%H-%M-%S}")
    main()


if __name__ == "__main__":
    _main()
