# @package _global_
# The selection protocol (docs/findings.md): every encoder gets the same budget, a grid of 8
# candidates over its own width (x1, x2: model.d_model, model.hidden for the LSTM), its dropout
# (0, 0.25) and the training objective (objective=absolute, the paper's targets, or
# objective=motion_chunk, motion targets over 2 s chunks with temporal ensembling), on both object
# tasks; each candidate is judged by closed-loop success on 10 *validation* trials (seeds disjoint
# from the test trials and the demonstrations) on the default scene. Two more blocks:
# - mamba_paper: the paper's Mamba, its architecture fixed, over the objectives (absolute, motion,
#   motion_chunk, motion_loop, motion_chunk_refit, motion_chunk_refit_arm) on the paper's fixed scene
#   (scene=fixed), where the paper's figures stand, and (block mamba_paper_pick, in the same choice)
#   the pick by validation trials (pick=validation, conf/pick) with the arm refit, judged on the
#   validation trials after the pick's own (evaluate.first_trial=20); both at the three training
#   seeds the goal names (successes summed over them): its choice becomes +model=mamba_paper's default;
# - bi_act: the whole-episode Transformer with absolute chunked targets and ensembling (Bi-ACT's
#   policy, proprioceptive), over width, dropout and the chunk (10, 20 periods).
# The last block measures each robustness measure alone on Mamba at the paper's configuration
# and objective (its effect). The effect table reads the loop gains of that block and of each
# grid's runs at the paper's width, dropout and objective (`probe`); the other runs skip the
# probes. 132 runs (study.only=[mamba,mamba_effect] runs those blocks alone):
#   python -m ssm_imitation +experiment=select hydra/launcher=local_parallel    (or =slurm)
#   python -m ssm_imitation.report multirun/select     (the choice per encoder and task)
# Running it again resumes it: finished runs are not redone.
figures: false  # the runs' own figures (figures=true draws them)
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/${study.name}
    subdir: .jobs/${hydra.job.num}  # Hydra's own job folders (logs); each run's folder is <sweep dir>/<job name>
  sweeper:
    params:
      study.job: range(0,${study.jobs})
evaluate:
  split: validation
  trials: 10
study:
  name: select
  job: null
  only: null
  jobs: ${ssm.study_jobs:${study.blocks},${study.only}}
  blocks:
    mamba:
      base: [+model=mamba_paper, window=w20, pick=none]
      sweep: {task: [cup_placing, case_loading], model.d_model: [16, 32], model.dropout: [0.0, 0.25], objective: [absolute, motion_chunk]}
      probe: {model.d_model: [16], model.dropout: [0.25], objective: [absolute]}
    lstm:
      base: [+model=lstm, window=w20]
      sweep: {task: [cup_placing, case_loading], model.hidden: [50, 100], model.dropout: [0.0, 0.25], objective: [absolute, motion_chunk]}
      probe: {model.hidden: [50], model.dropout: [0.25], objective: [absolute]}
    transformer_full:
      base: [+model=transformer, window=full, evaluate.lpf_tau=0.3]
      sweep: {task: [cup_placing, case_loading], model.d_model: [32, 64], model.dropout: [0.0, 0.25], objective: [absolute, motion_chunk]}
      probe: {model.d_model: [32], model.dropout: [0.25], objective: [absolute]}
    transformer_w20:
      base: [+model=transformer, window=w20, evaluate.lpf_tau=0.3]
      sweep: {task: [cup_placing, case_loading], model.d_model: [32, 64], model.dropout: [0.0, 0.25], objective: [absolute, motion_chunk]}
      probe: {model.d_model: [32], model.dropout: [0.25], objective: [absolute]}
    bi_act:
      base: [+model=transformer, window=full, objective=chunk]
      sweep: {task: [cup_placing, case_loading], model.d_model: [32, 64], model.dropout: [0.0, 0.25], objective.chunk: [10, 20]}
      probe: {model.d_model: [32], model.dropout: [0.25], objective.chunk: [20]}
    mamba_paper:
      base: [+model=mamba_paper, window=w20, scene=fixed, pick=none]
      sweep: {task: [cup_placing, case_loading], objective: [absolute, motion, motion_chunk, motion_loop, motion_chunk_refit, motion_chunk_refit_arm], train.seed: [0, 1, 2]}
    mamba_paper_pick:
      base: [+model=mamba_paper, window=w20, scene=fixed, pick=validation, evaluate.first_trial=20]
      sweep: {task: [cup_placing, case_loading], objective: [motion_chunk_refit_arm], train.seed: [0, 1, 2]}
    mamba_effect:
      base: [+model=mamba_paper, window=w20, objective=absolute, pick=none]
      sweep: {task: [cup_placing, case_loading], robust: [noise, bound, dropout, dart, feedback]}
