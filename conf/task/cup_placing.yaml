# Grasp an empty cup (7 cm x 9 cm) and place it upright in a 12 cm square.
name: cup_placing
env_name: CupPlacing            # robosuite environment registered by ssm_imitation.envs
control_period: 0.1       # model period of the demonstrations and of training (s)
max_duration: 22.0        # episode limit (s)
max_steps: ${ssm.steps:${task.max_duration},${task.control_period}}  # episode limit in model steps
scene: ${scene.cup_placing}     # this task's section of the scene group (conf/scene/*.yaml): per-trial variation
# Closed-loop metrics of the task (ssm_imitation.evaluate.online):
trajectory_reference: false  # compare each trial's follower with the nearest test demonstration (rad RMS)
stop_after_cycles: null       # check that the arm completes this many up-down cycles and then stays still; null = no check
# Layout, in the robot base frame (x forward, y left) on the table top (m); see ssm_imitation/envs/task_env.py.
object_pos: [0.27, 0.10]  # nominal centre of the cup's bottom (m)
target_pos: [0.27, -0.10] # centre of the 12 cm target square (m)
# Success: cup centre over the square, resting, upright, released.
tilt_limit: 0.26          # upright bound (rad, 15 deg): a standing cup tilts < 1 deg, a cup leaning on
                          #   anything is past 15 deg, the empty cup tips over at ~42 deg (CoM 3.8 cm high)
release_angle: 0.73       # finger A opening counted as released (rad, 42 deg: fingertip gap ~ 8 cm = cup + 1 cm)
