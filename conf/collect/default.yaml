# Demonstration collection by bilateral teleoperation with the simulated operator.
n_demos: 24     # demonstrations kept (successful ones)
n_train: 18     # of which train; the rest are test
