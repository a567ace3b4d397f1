"""RAFT-Stereo: network, model folders, depth estimator, training."""
