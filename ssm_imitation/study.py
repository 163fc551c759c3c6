"""Studies: experiments made of many runs (the paper's analyses, the selection protocol).

A study is the `study` node of an experiment config (conf/experiment/<name>.yaml):

    study:
      name: select          # its sweep folder is multirun/<name>: running it again resumes it
      job: null             # set per Hydra job by the sweep: study.job=range(0,${study.jobs})
      only: null            # the names of the blocks to run; null = all
      jobs: ${ssm.study_jobs:${study.blocks},${study.only}}   # how many (computed)
      blocks:               # name -> the runs of a block: its `base` overrides and every combination of `sweep`
        mamba:
          base: [+model=mamba, window=w20]
          sweep: {task: [cup_placing, case_loading], model.dropout: [0.0, 0.25]}
          probe: {model.dropout: [0.25]}  # optional: only these jobs probe the loop gains

`probe` (optional) names swept values: the block's jobs that have them probe the closed loop's
gains, as every closed-loop evaluation does; the others skip the probes
(`evaluate.stability_every=null`): for a study that reads the gains of some runs only.

Blocks are a mapping, so an experiment can take another's with its defaults list and add its
own. `study_jobs(study)` lists the jobs as (name, overrides); the name (the block's and the swept
values) is the job's run folder under the sweep folder. Any Hydra launcher (joblib, Slurm) runs a
study, and a killed study run again redoes no finished job (each run folder caches its stages).

The jobs are listed longest first (`expected_cost`, a fixed function of a job's overrides; ties in
the blocks' order), so that parallel workers, which take the jobs in order, finish together
instead of one long run keeping one busy while the others idle (longest processing time first).
The order changes no result.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from omegaconf import DictConfig, OmegaConf

from ssm_imitation.errors import ConfigError


@dataclass(frozen=True)
class Job:
    name: str  # run folder name, unique in the study
    overrides: tuple[str, ...]  # Hydra overrides of this run, added to the command line's


def _value(v) -> str:
    return "null" if v is None else str(v).lower() if isinstance(v, bool) else str(v)


def _short(key: str) -> str:
    """A swept key as it appears in a job name: its last part ("model.dropout" -> "dropout")."""
    return key.lstrip("+~").split("/")[-1].split(".")[-1].split("@")[0]


def study_jobs(study: Mapping | DictConfig) -> list[Job]:
    """Every job of the study, in order (see the module docstring)."""
    study = OmegaConf.to_container(study, resolve=True) if isinstance(study, DictConfig) else dict(study)
    return block_jobs(study.get("blocks") or {}, study.get("only"), study.get("name"))


def block_jobs(blocks: Mapping, only: Sequence[str] | None = None, study: str | None = None) -> list[Job]:
    """The jobs of `blocks` (name -> {base, sweep}), those of the blocks named in `only` (None: all)."""
    if isinstance(blocks, DictConfig):
        blocks = OmegaConf.to_container(blocks, resolve=True)
    unknown = sorted(set(only or ()) - set(blocks))
    if unknown:
        raise ConfigError(f"study {study!r}: study.only names {unknown}, the blocks are {sorted(blocks)}")
    jobs: list[Job] = []
    for block, spec in blocks.items():
        if only is not None and block not in only:
            continue
        base = list((spec or {}).get("base") or [])
        sweep = dict((spec or {}).get("sweep") or {})
        probe = {k: {_value(v) for v in vals} for k, vals in dict((spec or {}).get("probe") or {}).items()}
        if set(probe) - set(sweep):
            raise ConfigError(f"study {study!r}, block {block!r}: probe names {sorted(set(probe) - set(sweep))}, "
                              f"which the block does not sweep ({sorted(sweep)})")
        for values in itertools.product(*[list(v) for v in sweep.values()]) if sweep else [()]:
            pairs = [(k, _value(v)) for k, v in zip(sweep, values)]
            name = "-".join([block, *(f"{_short(k)}={v}" for k, v in pairs)])
            unprobed = any(v not in probe[k] for k, v in pairs if k in probe)
            jobs.append(Job(name, tuple(base + [f"{k}={v}" for k, v in pairs]
                                        + (["evaluate.stability_every=null"] if unprobed else []))))
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(f"study {study!r}: job names {dup[:3]} repeat; give the blocks distinct names")
    return sorted(jobs, key=lambda j: -expected_cost(j.overrides))  # stable: ties keep the blocks' order


# Relative training cost of a run by the encoder its overrides name, the first that matches (the
# Table I workload's training times: a w20 Transformer computes one window per output).
TRAIN_COST = (("transformer_w20", 4.0), ("replay", 0.05), ("transformer", 1.2), ("lstm", 1.0), ("mamba", 1.0))
ONLINE_COST = 0.6  # the closed-loop stage, relative to a Mamba's training
PICK_COST = 20.0  # pick=validation (conf/pick): up to 10 members, each with 11 candidates' 10 validation trials
# The overrides whose config picks by default (conf/model/mamba_paper.yaml: pick=validation), unless `pick=none`.
PICKING = ("+model=mamba_paper", "+experiment/table2_row=mamba_w20", "+experiment/table2_row=mamba_w20_4x")


def expected_cost(overrides: Sequence[str]) -> float:
    """A job's expected cost, relative to one Mamba training, from its overrides alone (for the
    order of the jobs): the encoder's training cost (x `objective.rollout` passes, x
    `objective.chunk` ** 0.25 for the wider head and targets, x PICK_COST with `pick=validation`)
    plus the closed-loop stage unless `stages` leaves it out."""
    text = " ".join(overrides)
    if "transformer" in text and "window=w20" in text:
        text += " transformer_w20"
    train = next((c for name, c in TRAIN_COST if name in text), 1.0)
    values = dict(o.lstrip("+").split("=", 1) for o in overrides if "=" in o)
    train *= float(values.get("objective.rollout", 1)) * float(values.get("objective.chunk", 1)) ** 0.25
    picks = values.get("pick", "validation" if any(o in PICKING for o in overrides) else "none") == "validation"
    train *= PICK_COST if picks else 1.0
    online = "stages" not in values or "evaluate_online" in values["stages"]
    return train + (ONLINE_COST if online else 0.0)


def count_jobs(blocks, only=None) -> int:
    """The number of jobs of `blocks` (the `ssm.study_jobs` resolver: the sweep's range)."""
    return len(block_jobs(blocks, None if only is None else list(only)))
