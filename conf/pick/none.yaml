# @package _global_
# How a run's executed weights are chosen (the train.members / pick keys, conf/train/default.yaml).
# This preset: no pick, the keys as train/default.yaml sets them (one encoder, or with
# train.members > 1 a seed ensemble executed as the members' mean).
{}
