"""The command-line tools beside the stages: the input store, the RL runs on a cluster, the closing summary."""
