# @package _global_
# The paper, reproduced (docs/configuration.md, "Studies"): every analysis over the training seeds
# sweep_scale.seeds (0, 1, 2; scale=quick: 0), then `python -m ssm_imitation.report multirun/paper`
# writes multirun/paper/report/paper.md beside the paper's numbers. The blocks:
# - Table II (table2_*: the blind baselines, the selected rows, the paper's rows; +experiment=table2
#   runs these alone, into the same sweep folder), on the default varied scene and on the paper's
#   fixed scene (scene=fixed), where the paper's figures stand;
# - Table I: its four rows on the up-down tasks (its cup-placing and case-loading cells are the
#   Table II runs of the same rows: the low-pass filter acts at execution only);
# - execution effects: the Transformers without the 0.3 s low-pass filter (against table2_paper's
#   rows with it; 4x speed is table2_paper's mamba_w20_4x row);
# - fixed A: Mamba w=20 on cup placing, A fixed from -0.1, -0.5, -2.5, -12.5 or learned;
# - state dimension: d_state 1, 2, 4, 8, 16 (the loss curves);
# - gated MLP: off / on at d_state 2, 4, 6, 8, with 16 training and 8 test demos.
#   python -m ssm_imitation +experiment=paper hydra/launcher=local_parallel
# Killed and run again, it redoes no finished run.
figures: false  # a run's own figures: only where the report shows them (fixed_a); figures=true draws all
hydra:
  mode: MULTIRUN
  sweep:
    dir: multirun/${study.name}
    subdir: .jobs/${hydra.job.num}  # Hydra's own job folders (logs); each run's folder is <sweep dir>/<job name>
  sweeper:
    params:
      study.job: range(0,${study.jobs})
study:
  name: paper
  job: null
  only: null
  jobs: ${ssm.study_jobs:${study.blocks},${study.only}}
  blocks:
    table2_baselines:
      sweep:
        +experiment/table2_row: [replay_demo, replay_mean]
        task: ${sweep_scale.tasks}
        scene: ${sweep_scale.scenes}
        train.seed: [0]  # they train nothing: every training seed gives the same 20 trials, so they run once
    table2_selected:
      sweep:
        +experiment/table2_row: [mamba_selected, lstm_selected, transformer_full_selected, transformer_w20_selected,
                                 bi_act_selected]
        task: ${sweep_scale.tasks}
        scene: ${sweep_scale.scenes}
        train.seed: ${sweep_scale.seeds}
    table2_paper:
      sweep:
        +experiment/table2_row: [mamba_w20, mamba_w20_absolute, mamba_w20_4x, transformer_full_lpf, transformer_w20_lpf,
                                 lstm_w20]
        task: ${sweep_scale.tasks}
        scene: ${sweep_scale.scenes}
        train.seed: ${sweep_scale.seeds}
    table1:
      base: ["stages=[collect,train,evaluate_offline,report]"]
      sweep:
        +experiment/table1_row: [mamba_w20, transformer_full, transformer_w20, lstm_w20]
        task: ${sweep_scale.updown_tasks}
        train.seed: ${sweep_scale.seeds}
    no_lpf:
      sweep:
        +experiment/table2_row: [transformer_full, transformer_w20]
        task: ${sweep_scale.tasks}
        train.seed: ${sweep_scale.seeds}
    fixed_a:
      base: [+model=mamba_paper, window=w20, pick=none, task=cup_placing, "stages=[collect,train,evaluate_offline,report]",
             figures=true]  # the report shows their state responses
      sweep:
        a_init: [fixed_0.1, fixed_0.5, fixed_2.5, fixed_12.5, learned]
        train.seed: ${sweep_scale.seeds}
    state_dim:
      base: [+model=mamba_paper, window=w20, pick=none, task=cup_placing, "stages=[collect,train,evaluate_offline,report]"]
      sweep:
        model.d_state: [1, 2, 4, 8, 16]
        train.seed: ${sweep_scale.seeds}
    gmlp:
      base: [+model=mamba_paper, window=w20, pick=none, task=cup_placing, "collect.n_train=${sweep_scale.gmlp_n_train}", "stages=[collect,train,evaluate_offline,report]"]
      sweep:
        model.gmlp: [false, true]
        model.d_state: [2, 4, 6, 8]
        train.seed: ${sweep_scale.seeds}
