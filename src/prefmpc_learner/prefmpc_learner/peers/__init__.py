"""The peers: methods that tune the MPC from the same preferences without learning an
objective, as strategies of the same loop (`peer_loop.PeerStrategy`): GLISp (`glisp`) and
preference-based Bayesian optimization with a pairwise GP (`prefbo`, `pref_gp`), both over
C^0's box of log10 diagonal weights with the AL runs' label budget."""
