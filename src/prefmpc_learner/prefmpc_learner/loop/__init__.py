"""prefmpc_learner.loop."""
