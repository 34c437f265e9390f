"""prefmpc_learner.peers."""
