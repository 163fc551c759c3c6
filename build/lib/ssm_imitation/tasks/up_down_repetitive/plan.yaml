# Operator plan: up-and-down for 10 s (5 strokes of 10 cm, 1 s up, 1 s down), then hold.
# Targets: gripper site = anchor + offset_m (m, robot base frame: x forward, y left, z up);
# rpy_deg: site orientation in the base frame (deg; [0, 180, 0] = hand pointing down);
# gripper: finger-A angle (deg) or "grip"; jitter_m: per-trial random target offset bound (m).
rpy_deg: [0, 180, 0]
segments:
  - {name: to_start, duration_s: 0.6, to: {anchor: base, offset_m: [0.25, 0.0, 0.10]}, gripper: 30, jitter_m: 0.005}
  - repeat: 5
    segments:
      - {name: up, duration_s: 1.0, to: {anchor: base, offset_m: [0.25, 0.0, 0.20]}, jitter_m: 0.008}
      - {name: down, duration_s: 1.0, to: {anchor: base, offset_m: [0.25, 0.0, 0.10]}, jitter_m: 0.008}
  - {name: hold, duration_s: 0.3}
