"""The AL loop (alg:ALloop) and its interchangeable parts: `al_loop.ALLoop` (an ask/tell state
machine that names no strategy), `strategies` (random, pool-based, query synthesis, all
labels), `acquisitions` (pool scores), `qs_states` (query synthesis's state rules), `recipes`
(how a theta is learned), each registered by name in `prefmpc_learner.registries`;
`problem` (C^0, D^0, the pool, the evaluation states, the random streams), `requests` (what a
loop asks and reports), `distances` and `selection` (the paper's geometry and selection
rules), `drive` (driving loops without ROS) and `make.make_loop`."""
