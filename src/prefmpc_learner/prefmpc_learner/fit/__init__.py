"""How a theta is fitted to labelled pairs: the paper's surrogate sigma_theta trained by Adam
and L-BFGS-B (`surrogate`, `paper_fit`), prefmpc's certified convex fits (`diagonal_fit`,
`convex_fit`, `prefmpc_fit`), the model of the person's answers (`label_model`), the policy
search on that model's utility (`policy_search`), the information measures of labels
(`information`) and the `candidate.Candidate` an iteration produces. Pure functions of the
data: nothing here knows the AL loop."""
