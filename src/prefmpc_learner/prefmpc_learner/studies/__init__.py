"""prefmpc_learner.studies."""
