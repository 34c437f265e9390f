"""prefmpc_learner.config."""
