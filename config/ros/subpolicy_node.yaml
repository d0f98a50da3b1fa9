# Parameters of the sub-policy executor node (index -1: one node hosts all K sub-policies).
/kitchen/subpolicy_node:
  ros__parameters:
    checkpoint: runs/trainer_node/checkpoint.pt
    index: -1
