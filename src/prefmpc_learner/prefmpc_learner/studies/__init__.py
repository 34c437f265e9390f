"""One-off research studies, runnable (``python -m prefmpc_learner.studies.<name>``) and never
imported by the product: what the learner could do with the oracle's answers
(`oracle_pool`, `oracle_study`), a greedy oracle bound on any pool score (`pool_bound`), the
policy search's ceiling with the oracle's scores (`search_ceiling`), and how well each model of
the answers predicts held-out answers (`label_accuracy`)."""
