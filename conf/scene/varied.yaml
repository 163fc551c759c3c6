# Per-trial scene variation (the default): seeded from the trial's seed (ssm_imitation/envs/scene.py),
# one section per task (each task's config takes its own as task.scene). What the arm meets on
# contact varies over ranges a hand-set-up table shows; what only a camera could see stays small
# enough that a grasp aimed at the nominal place still works. Where the sizes come from:
# - objects and targets are put down by hand at marked spots, without a jig: a person puts an
#   object back to within about 1-2 cm, a tray (carried with both hands, no mark) to within about 6 cm;
# - pads under a target: a mat, a book, a coaster (0-2 cm);
# - masses: the same geometry in paper, plastic or with contents (0.5-2x); friction of paper,
#   plastic, glazed surfaces against rubber-like pads (0.6-1.2x of the nominal).
name: varied
up_down_repetitive: {}  # no objects
up_down_twice: {}
cup_placing:
  target: tray                     # the 12 cm square is a tray with a 3 cm rim the cup meets on contact
  object_offset_m: [0.0035, 0.0035]  # cup (x, y) half-range: camera-only, kept as the fixed scene's 5 mm
  target_offset_m: [0.06, 0.06]    # tray (x, y): a misplaced cup meets the rim (12 cm inside, cup 7 cm)
  target_height_m: [0.0, 0.02]     # pad under the tray: met at touch-down
  mass_scale: [0.5, 2.0]           # x 50 g
  friction_scale: [0.6, 1.2]       # x 1.0
case_loading:
  object_offset_m: [0.015, 0.003]  # box along its 21 cm length (the grasp across 3 cm still holds it; the
                                   #   offset shows at the case's end walls) / across (camera-only, small)
  target_offset_m: [0.02, 0.0]     # case along its length: the box meets an end wall (1 cm clearance)
  target_height_m: [0.0, 0.01]     # mat under the case: met at touch-down
  mass_scale: [0.5, 2.0]           # x 60 g
  friction_scale: [0.6, 1.2]       # x 0.8
