"""How a theta is learned from the labelled pairs: one module per recipe, each a `base.Recipe`
registered by name in `prefmpc_learner.registries.RECIPES` (the paper's, prefmpc's)."""
