# Grasp a paper box (21 x 3 x 8 cm) and place it upright in a case 22 cm wide (1 cm clearance).
name: case_loading
env_name: CaseLoading            # robosuite environment registered by ssm_imitation.envs
control_period: 0.1       # model period of the demonstrations and of training (s)
max_duration: 20.0        # episode limit (s)
max_steps: ${ssm.steps:${task.max_duration},${task.control_period}}  # episode limit in model steps
placement_noise: 0.005    # object placement error bound (m)
