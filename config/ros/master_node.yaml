# Parameters of the master node.
/kitchen/master_node:
  ros__parameters:
    checkpoint: runs/trainer_node/checkpoint.pt   # policy checkpoint; setting it reloads
