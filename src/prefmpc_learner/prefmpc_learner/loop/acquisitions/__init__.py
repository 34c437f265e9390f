"""The pool-based strategy's scores: one module per acquisition, each a `base.Acquisition`
registered by name in `prefmpc_learner.registries.ACQUISITIONS` (the paper's U x D^k and U
alone, BALD, expected error reduction, and expected error reduction on the policy search's
own choice)."""
