# Up-and-down motion repeated for 10 s.
name: up_down_repetitive
env_name: UpDownRepetitive            # robosuite environment registered by ssm_imitation.envs
control_period: 0.1       # model period of the demonstrations and of training (s)
max_duration: 18.0        # episode limit (s): the operator's slowest demos (timing CV 0.15, pauses) take ~15 s
max_steps: ${ssm.steps:${task.max_duration},${task.control_period}}  # episode limit in model steps
scene: ${scene.up_down_repetitive}     # this task's section of the scene group (conf/scene/*.yaml): per-trial variation
# Closed-loop metrics of the task (ssm_imitation.evaluate.online):
trajectory_reference: true  # compare each trial's follower with the nearest test demonstration (rad RMS)
stop_after_cycles: null       # check that the arm completes this many up-down cycles and then stays still; null = no check
