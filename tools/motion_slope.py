"""How much of the demonstrated motion a trained encoder predicts, teacher-forced on its test demos.

    python tools/motion_slope.py RUN_DIR [RUN_DIR ...] [--demos FOLDER]

For each run folder (its model.safetensors and config.yaml), the encoder runs in sequence mode on
the follower signals of the run's test demonstrations; for every chunk row j (row 0 alone without
chunks) the arm's predicted motion pred_j(t) - follower(t) (7 angles, rad) is regressed through
the origin on the demonstrated leader(t + horizon + j) - follower(t). A slope of 1 predicts the
whole motion; below 1 the predicted motion is damped (a policy that executes it moves slower
than its demonstrations). Prints one line per run: the slope at rows 0, 4, 9, 14, 19 (those the
chunk has). The demonstrations are the run's set (`data.root` and the config's collection), or
`--demos`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ssm_imitation.data import demo_folder, load_demos  # noqa: E402
from ssm_imitation.data.batching import make_batch  # noqa: E402
from ssm_imitation.models.sequence import eval_pass  # noqa: E402
from ssm_imitation.policy.checkpoint import load_policy  # noqa: E402
from ssm_imitation.train.objective import ARM_ANGLES, predicted_chunk  # noqa: E402

ROWS = (0, 4, 9, 14, 19)


def motion_slopes(model, episodes, horizon: int) -> list[float]:
    """Per chunk row, the through-origin slope of the predicted arm motion on the demonstrated one."""
    batch = make_batch(episodes, horizon, model.chunk)
    pred = predicted_chunk(model, eval_pass(model, batch.obs.to(model.float_dtype), batch.is_init))
    follower = batch.obs[..., None, ARM_ANGLES].double()  # [B, T, 1, 7]
    shown = (batch.targets[..., ARM_ANGLES].double() - follower)[batch.masks]  # [steps with row j, 7] per row
    said = (pred[..., ARM_ANGLES].double() - follower)[batch.masks]
    rows = torch.nonzero(batch.masks)[:, 2]  # the chunk row of each masked entry
    num = torch.zeros(model.chunk, dtype=torch.float64).index_add_(0, rows, (said * shown).sum(-1))
    den = torch.zeros(model.chunk, dtype=torch.float64).index_add_(0, rows, (shown * shown).sum(-1))
    return (num / den).tolist()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--demos", type=Path, default=None, help="the demonstration set (default: the run's)")
    args = p.parse_args()
    for run in args.runs:
        cfg = OmegaConf.load(run / "config.yaml")
        folder = args.demos or demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
        model = load_policy(run)
        slopes = motion_slopes(model, load_demos(folder).episodes("test"), int(cfg.train.horizon))
        rows = [j for j in ROWS if j < len(slopes)]
        print(f"{run.name}: " + ", ".join(f"row {j} {slopes[j]:.2f}" for j in rows))


if __name__ == "__main__":
    main()
