# Grasp an empty cup (7 cm x 9 cm) and place it upright in a 12 cm square.
name: cup_placing
env_name: CupPlacing            # robosuite environment registered by ssm_imitation.envs
control_period: 0.1       # model period of the demonstrations and of training (s)
max_duration: 16.0        # episode limit (s)
max_steps: ${ssm.steps:${task.max_duration},${task.control_period}}  # episode limit in model steps
placement_noise: 0.005    # object placement error bound (m)
