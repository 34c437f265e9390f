"""prefmpc_learner.fit."""
