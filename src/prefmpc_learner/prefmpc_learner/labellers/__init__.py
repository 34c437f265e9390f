"""prefmpc_learner.labellers."""
