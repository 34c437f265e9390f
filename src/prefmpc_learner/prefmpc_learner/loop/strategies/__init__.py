"""How an AL run gets its pairs: one module per strategy, each a `base.Strategy` registered by
name in `prefmpc_learner.registries.STRATEGIES` (random sampling, pool-based AL, query
synthesis, all labels). The peers, which learn no objective, are strategies too
(`prefmpc_learner.peers`)."""
