# Operator plan: grasp the empty cup (7 cm x 9 cm) from above by its top wall, lift, carry it to the
# nominal 12 cm square, set it down upright (a tray: landing on the floor ends the descent; meeting
# the rim makes the operator back off, shift away from it by step_m, half as far after a reversal,
# and retry), release, retreat.
# Anchors (env.anchors(), nominal, world): cup = centre of the cup's bottom; target = centre of the
# square's surface.
# Targets: gripper site (between the pads) = anchor + offset_m (m, robot base-frame axes);
# rpy_deg: site orientation in the base frame (deg; [0, 180, 90] = hand down, fingers closing along y);
# gripper: finger-A angle (deg; 60 deg = 105 mm fingertip gap) or "grip" (squeeze with the trial's
# grip moment); jitter_m: per-trial random target offset bound (m, each axis); on_contact: yield =
# when the hand meets an obstacle the operator stops pushing, pauses and retries; realign: see
# above (elsewhere it pushes through, e.g. the weight of the lifted cup).
rpy_deg: [0, 180, 90]
segments:
  - {name: approach, duration_s: 2.0, to: {anchor: cup, offset_m: [0.0, 0.0, 0.15]}, gripper: 60, jitter_m: 0.01}
  - {name: descend, duration_s: 1.2, to: {anchor: cup, offset_m: [0.0, 0.0, 0.068]}, jitter_m: [0.002, 0.002, 0.004], on_contact: yield}  # grasp height
  - {name: grasp, duration_s: 0.8, gripper: grip}
  - {name: lift, duration_s: 1.2, to: {anchor: cup, offset_m: [0.0, 0.0, 0.13]}, jitter_m: 0.005}
  - {name: transfer, duration_s: 2.0, to: {anchor: target, offset_m: [0.0, 0.0, 0.13]}, jitter_m: 0.01}
  - {name: lower, duration_s: 1.4, to: {anchor: target, offset_m: [0.0, 0.0, 0.071]}, jitter_m: 0.004, on_contact: realign, step_m: 0.02}
  - {name: release, duration_s: 0.8, gripper: 60}
  - {name: retreat, duration_s: 1.2, to: {anchor: target, offset_m: [0.0, 0.0, 0.15]}, jitter_m: 0.01}
  - {name: hold, duration_s: 0.8}
