"""Test helper: RMSNorm weights that are not all ones, so that every path is seen to use them."""

import torch


def with_random_norm_weights(module: torch.nn.Module, low: float = 0.5, high: float = 1.5) -> torch.nn.Module:
    """`module` with the weight of each of its RMSNorms drawn uniformly from [low, high)."""
    with torch.no_grad():
        for norm in (m for m in module.modules() if isinstance(m, torch.nn.RMSNorm)):
            norm.weight.uniform_(low, high)
    return module
