# Grasp a paper box (21 x 3 x 8 cm) and place it upright in a case 22 cm wide (1 cm clearance).
name: case_loading
env_name: CaseLoading            # robosuite environment registered by ssm_imitation.envs
control_period: 0.1       # model period of the demonstrations and of training (s)
max_duration: 24.0        # episode limit (s)
max_steps: ${ssm.steps:${task.max_duration},${task.control_period}}  # episode limit in model steps
scene: ${scene.case_loading}     # this task's section of the scene group (conf/scene/*.yaml): per-trial variation
# Closed-loop metrics of the task (ssm_imitation.evaluate.online):
trajectory_reference: false  # compare each trial's follower with the nearest test demonstration (rad RMS)
stop_after_cycles: null       # check that the arm completes this many up-down cycles and then stays still; null = no check
# Layout, in the robot base frame (x forward, y left) on the table top (m); see ssm_imitation/envs/task_env.py.
# Box and case have their long side along x; the case is fixed to the table.
object_pos: [0.26, 0.10]  # nominal centre of the box's bottom face (m)
case_pos: [0.26, -0.10]   # centre of the case's underside (m); inner 22 x 5 cm, 5 cm deep (tasks/case_loading/case.xml)
# Success: box centre over the inner floor, resting on it (not on the rim), upright, released.
tilt_limit: 0.17          # upright bound (rad, 10 deg): the 21 cm box fits the 22 cm cavity up to ~9 deg;
                          #   a box leaning on a long wall tilts ~20 deg
release_angle: 0.34       # finger A opening counted as released (rad, 19.5 deg: fingertip gap ~ 4 cm = box + 1 cm)
