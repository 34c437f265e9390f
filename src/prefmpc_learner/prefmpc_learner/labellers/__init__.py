"""Who answers a preference query when no person does: `paper` is the paper's rule Pi_kappa
(settling time, then max |u|, eq:results:complex:prefFunc) with optional noisy teachers. The
experiment, `run_direct` and the oracle node ask a labeller; the human node is the person."""
