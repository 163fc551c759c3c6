# The paper's figures, in one place ("Mamba as a motion encoder for robotic imitation learning",
# T. Tsuji; real CRANE-X7, bilateral teleoperation). Each value names where it comes from. Units:
# RMSE joins angles (rad) and torques (N*m) in one number (Table I), success is k of 20 trials.
source: "T. Tsuji, Mamba as a motion encoder for robotic imitation learning"
table1:  # Table I "Comparison of estimation error": mean and std over test trials (6 per task)
  where: Table I
  tasks: [up_down_repetitive, up_down_twice, cup_placing, case_loading]
  rows:
    lstm_w20:
      label: LSTM
      mean: [0.449, 0.418, 0.812, 0.916]
      std: [0.350, 0.275, 0.346, 0.456]
    transformer_full:
      label: Transformer (w=T)
      mean: [0.132, 0.387, 0.135, 0.137]
      std: [0.054, 0.304, 0.053, 0.056]
    transformer_w20:
      label: Transformer (w=20)
      mean: [0.330, 0.863, 0.296, 1.09]
      std: [0.264, 0.501, 0.159, 0.34]
    mamba_w20:
      label: Mamba (w=20)
      mean: [0.277, 0.164, 0.262, 0.230]
      std: [0.236, 0.142, 0.155, 0.029]
table2:  # Table II "Success rate in experiment": successes of 20 trials on the real robot
  where: Table II
  trials: 20
  tasks: [cup_placing, case_loading]  # the paper's "Cup Placing" and "Storing" columns
  rows:
    transformer_full_lpf: {label: "Transformer (w=T)", successes: [16, 13]}
    transformer_w20_lpf: {label: "Transformer (w=20)", successes: [0, 4]}
    mamba_w20: {label: "Mamba (w=20)", successes: [20, 18]}
    mamba_w20_4x: {label: "Mamba (w=20, 4x speed)", successes: [19, 14]}
text:  # claims of section IV, quoted in short
  learned_a_rmse:
    where: "Section IV-B, Fig. 'RMSE of fixed A matrices' (red dotted line)"
    mean: 0.451
    std: 0.216
  fixed_a:
    where: "Section IV-B, Fig. 'RMSE of fixed A matrices'"
    claim: "too large or too small fixed A deteriorates the prediction; A in an appropriate range (minima -0.5, -2.5) predicts better than a learned A"
  learned_a_stays:
    where: "Section IV-B, Fig. 'Time responses of variables in state space' (b)"
    claim: "a learned A does not deviate significantly from its initial values -1"
    initial: -1.0
  state_spread:
    where: "Section IV-B, Fig. 'Time responses of variables in state space' (a)"
    claim: "with A too large (-0.1) or too small (-12.5) the state varies little between trials; with -0.5 and -2.5 it is widely distributed"
  state_dim:
    where: "Section IV-B, Fig. 'Loss curves for different SSM dimensionalities'"
    claim: "as the SSM dimension increases the test loss decreases, but beyond a certain dimension the improvement becomes negligible"
  gmlp:
    where: "Section IV-B, Fig. 'Performance comparison with and without gMLP' (16 train / 8 test trials of cup placing)"
    claim: "no significant difference with and without gMLP at SSM dimension 6 or higher; at 4 or lower, without gMLP is better"
  lpf:
    where: "Section IV-C"
    claim: "a first-order low-pass filter of 0.3 s on the Transformer's output suppresses its vibration and improves the success rate"
  speedup:
    where: "Section IV-C, Table II (4x speed row)"
    claim: "at a 25 ms period (4x speed) the overall decrease in success rate is minimal"
