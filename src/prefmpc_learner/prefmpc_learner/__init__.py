"""prefmpc_learner: preference learning of MPC objectives with active learning.

The science, ROS-free, by concern (each subpackage's docstring says what it holds):
`config` (ALConfig), `labellers` (who answers), `fit` (fitting a theta to labels), `loop` (the
AL loop and its registered parts), `peers` (GLISp, preference BO), `experiment` (``prefmpc
experiment``), `studies` (one-off research, never imported by the product); the leaves
`trajectory`, `metrics`, `blas`, `jsonio` and `registries` (names of the extension points).
The nodes sit at the top: `learner_node`, `oracle_node`, with `messages` and
`episode_record`. Import the submodules directly; importing the package imports nothing.
"""
