"""Evaluation: offline RMSE on held-out demonstrations (`offline`), closed-loop trials (`online`)."""
