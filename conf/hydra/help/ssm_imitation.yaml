# `python -m ssm_imitation --help` (and `ssm-imitation --help`): the groups and the main options.
app_name: ssm_imitation
header: |-
  ssm_imitation: imitation learning from bilateral teleoperation on a simulated CRANE-X7,
  comparing motion encoders (Mamba, LSTM, Transformer). Collects teleoperated demonstrations,
  trains an encoder, evaluates it offline and in closed loop, writes a run folder.
footer: |-
  Hydra's own flags: --hydra-help. Print the composed config: --cfg job (add --resolve to resolve it).
template: |-
  ${hydra.help.header}

  Usage: python -m ssm_imitation +model=NAME [GROUP=OPTION ...] [KEY=VALUE ...] [--multirun]
         (console script: ssm-imitation; collection only: ssm-imitation-collect; server: ssm-imitation-serve)

  == Config groups (GROUP=OPTION; model is required and added with +model=) ==
  $APP_CONFIG_GROUPS

  == Main options ==
  seed=0                              one seed from which every stage derives its own
  stages=[collect,train,evaluate_offline,evaluate_online,report]   the stages to run, in this order
  figures=true                        the run's PNG figures (the studies draw them only where their report shows them)
  data.root=PATH                      demonstration cache (env SSM_IMITATION_DATA; default ~/.cache/ssm_imitation/demos)
  collect.n_demos=24 collect.n_train=18   demonstrations collected, and how many train
  train.epochs=200 train.batch_size=6 train.lr=1e-3   training
  task.control_period=0.1             model period of demonstrations and training (s)
  evaluate.trials=20                  closed-loop trials
  evaluate.control_period=null        model period at execution (s; null = the task's; 0.025 = 4x speed)
  evaluate.lpf_tau=null               low-pass time constant on the policy output (s; null = off)
  evaluate.video=true                 write (and log) a video of the first closed-loop trial
  logger=csv                          metrics through TorchRL's loggers: csv, tensorboard, wandb, mlflow
  scale=quick                         a smoke run (5 demos, 5 epochs, 1 trial)
  +experiment=paper                   the paper's studies (with --multirun): paper, table2, select
  hydra.run.dir=RUN                   resume an interrupted run, or add stages to a finished one

  Examples:
    python -m ssm_imitation +model=mamba task=case_loading
    python -m ssm_imitation +model=lstm scale=quick logger=tensorboard
    python -m ssm_imitation +experiment=table2 --multirun hydra/launcher=local_parallel

  ${hydra.help.footer}
