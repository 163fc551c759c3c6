# Operator plan: up-and-down twice (10 cm strokes, 1 s up, 1 s down), then stop and hold still.
# Units and keys as in up_down_repetitive/plan.yaml.
rpy_deg: [0, 180, 0]
segments:
  - {name: to_start, duration_s: 0.6, to: {anchor: base, offset_m: [0.25, 0.0, 0.10]}, gripper: 30, jitter_m: 0.005}
  - repeat: 2
    segments:
      - {name: up, duration_s: 1.0, to: {anchor: base, offset_m: [0.25, 0.0, 0.20]}, jitter_m: 0.008}
      - {name: down, duration_s: 1.0, to: {anchor: base, offset_m: [0.25, 0.0, 0.10]}, jitter_m: 0.008}
  - {name: hold, duration_s: 6.4}
