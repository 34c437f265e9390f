"""How query synthesis picks its state and opponent: one module per rule, each a
`base.StateRule` registered by name in `prefmpc_learner.registries.QS_STATES` (the paper's
farthest point, uniform, the most informative candidate, a duel with the search's rivals)."""
