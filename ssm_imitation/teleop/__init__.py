"""The simulated teleoperator: task plans (`plan`), IK on the bare CRANE-X7 (`ik`), the person at the
leader arm (`operator`), and pictures of a demonstration set (`pictures`). The collector that runs
them is `ssm_imitation.collect`."""
