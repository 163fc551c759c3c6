# Operator plan: grasp the paper box (21 x 3 x 8 cm, standing, long side along x) from above across
# its 3 cm in its top 2 cm, lift, carry it over the nominal case, lower it in (1 cm clearance on the
# length: when the box meets an end wall the operator backs off, shifts away from that wall by
# step_m, half as far after a reversal, and retries; landing on the floor ends the descent),
# release, retreat.
# Anchors (env.anchors(), nominal, world): box = centre of the box's bottom face; case = centre of the
# case's inner floor (top surface, 5 mm above the table; rim 5 cm above it).
# Keys and units as in cup_placing/plan.yaml.
rpy_deg: [0, 180, 90]
segments:
  - {name: approach, duration_s: 2.0, to: {anchor: box, offset_m: [0.0, 0.0, 0.14]}, gripper: 45, jitter_m: 0.01}
  - {name: descend, duration_s: 1.2, to: {anchor: box, offset_m: [0.0, 0.0, 0.062]}, jitter_m: [0.008, 0.002, 0.003], on_contact: yield}  # grasp point along the box
  - {name: grasp, duration_s: 0.8, gripper: grip}
  - {name: lift, duration_s: 1.4, to: {anchor: box, offset_m: [0.0, 0.0, 0.15]}, jitter_m: 0.005}
  - {name: transfer, duration_s: 2.2, to: {anchor: case, offset_m: [0.0, 0.0, 0.145]}, jitter_m: 0.004}
  - name: insert
    duration_s: 2.0
    to: {anchor: case, offset_m: [0.0, 0.0, 0.064]}
    jitter_m: [0.004, 0.003, 0.001]  # the person's aim over the case
    on_contact: realign
    step_m: 0.008            # first shift away from a wall met (m): about the clearance, 5 mm a side
  - {name: release, duration_s: 0.8, gripper: 60}
  - {name: retreat, duration_s: 1.2, to: {anchor: case, offset_m: [0.0, 0.0, 0.15]}, jitter_m: 0.01}
  - {name: hold, duration_s: 0.8}
