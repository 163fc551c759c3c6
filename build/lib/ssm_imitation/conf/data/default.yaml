# Demonstration cache (ssm_imitation.data). One folder per task, collection config and seed under
# `root`: <root>/<task name>-<12-hex hash>/ holding episodes/, data/ (memmapped TensorDict) and
# meta.json (schema version, rates in s, configs, seeds, per-episode success, train/test split).
root: ${oc.env:SSM_IMITATION_DATA,${oc.env:HOME}/.cache/ssm_imitation/demos}  # cache folder (path; env SSM_IMITATION_DATA overrides)
