# Demonstration cache: one folder per task and collection config under `root`.
root: ${oc.env:SSM_IMITATION_DATA,${oc.env:HOME}/.cache/ssm_imitation/demos}
