"""Who answers a query: the labeller protocol, the paper's rule and a suite of test tastes.

A labeller compares two closed-loop runs from the same initial state (`protocol.Labeller`);
a taste defined by a per-run score is a `scored.ScoredTaste`, whose person models (Bradley-Terry
answers, inconsistency on near-ties, flips) are options of every taste (`noise`). The built-ins
are registered by name in `LABELLERS`; a user's own labeller plugs in by import path
``package.module:factory`` (docs: labellers). Importing this package imports nothing.
"""
