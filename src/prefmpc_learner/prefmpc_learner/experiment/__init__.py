"""``prefmpc experiment``: the paper's comparison over many seeds, straight on the core (no
graph). `config` (what runs), `driver` (seeds in worker processes), `seed` (one seed: every
run and the best C^0 on held-out test states), `evaluation` (the scoring rule), `stats`
(intervals, paired differences, labels to a target), `tables` and `figures` (the outputs),
`output` (the files), `compare` (paired differences between two experiments), `cli`."""
