# The paper's literal "fixed position": objects within 5 mm of their nominal places (a square of
# half-side 5 / sqrt(2) mm), the target a flat 12 cm square on the table, nominal heights, masses
# and friction. Blind replays succeed here (docs/robot-and-tasks.md, "A benchmark that needs feedback").
name: fixed
up_down_repetitive: {}
up_down_twice: {}
cup_placing:
  target: square                   # a flat visual marker: nothing to meet on contact
  object_offset_m: [0.0035, 0.0035]
case_loading:
  object_offset_m: [0.0035, 0.0035]
