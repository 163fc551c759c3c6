"""The collection app: `python -m ssm_imitation.collect task=cup_placing [collect.n_demos=4] [seed=1]`
(console script `ssm-imitation-collect`).

Collects (or resumes, or finds cached) the demonstration set of the composed `task`, `collect` and
`bilateral` configs by teleoperation with the simulated operator (`ssm_imitation.teleop`) and
prints its folder (`data.root`/<task>-<hash>). Its primary config, conf/collect_app.yaml, is the
app's config with a run folder that names no model; Hydra's flags (--cfg job, --help,
--multirun) go anywhere on the command line (`config.hydra_argv`).

The config is checked first, as by the app (one line per problem, exit code 2); Ctrl-C keeps the
finished demonstrations, says how many and where, and exits with code 130 (run again to resume);
SIGTERM does the same with exit code 143.
"""

from __future__ import annotations

import os
import sys

import hydra
from omegaconf import DictConfig

from ssm_imitation.config import conf_dir, hydra_argv
from ssm_imitation.errors import Terminated, interrupt_on_sigterm

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering (stills); read when mujoco is first imported


@hydra.main(config_path=str(conf_dir()), config_name="collect_app", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    from ssm_imitation.config_schema import InvalidConfig, validate_config

    try:
        validate_config(cfg, HydraConfig.get().runtime.choices, require=())  # no model needed here
    except InvalidConfig as e:
        print("\n".join(f"error: {p}" for p in e.problems), file=sys.stderr)
        raise SystemExit(2) from None
    from ssm_imitation.data import DatasetError, demo_folder, finished_episodes
    from ssm_imitation.teleop.collection import collect

    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    try:
        print(collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed)))
    except DatasetError as e:
        raise SystemExit(f"error: {e}") from None
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (Terminated)
        how = "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
        print(f"{how}; {len(finished_episodes(folder))} of {cfg.collect.n_demos} demonstrations of "
              f"{cfg.task.name} are kept in {folder}; run the same command again to resume", file=sys.stderr)
        raise SystemExit(getattr(e, "exit_code", 130)) from None


def cli() -> None:
    """`python -m ssm_imitation.collect` and the console script `ssm-imitation-collect`: Hydra's flags
    anywhere on the line; SIGTERM stops it as Ctrl-C does."""
    interrupt_on_sigterm()
    sys.argv[1:] = hydra_argv(sys.argv[1:])
    try:
        main()
    except KeyboardInterrupt as e:  # before the collection started (imports, config composition)
        raise SystemExit(getattr(e, "exit_code", 130)) from None


if __name__ == "__main__":
    cli()
