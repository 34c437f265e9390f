"""prefmpc_learner.experiment.driver."""
