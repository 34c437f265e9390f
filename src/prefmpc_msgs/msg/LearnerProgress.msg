# What the labels have bought so far, for the labelling page: published by the learner on
# /learner/progress (reliable, transient-local, depth 1) after every fit, every withdrawal and at
# the end of the run, so the latest message is the whole current picture.
std_msgs/Header header
string strategy                        # the learner's strategy
prefmpc_msgs/ObjectiveParams theta     # the learned theta published last (version 0: none yet)
string showcase_state                  # id of the fixed initial state both closed loops start from
prefmpc_msgs/Trajectory published      # the published theta's closed loop from it (steps 0: none)
prefmpc_msgs/Trajectory reference      # the best C^0's closed loop from it (steps 0: none yet)
string reference_rule                  # how the best C^0 is chosen, for the page
string measure                         # name of the learner's label-only progress measure
string measure_caption                 # what the measure means, for the page
int32[] measure_iterations             # iteration k of each point of the measure
float64[] measure_values               # the measure after iteration k, in [0, 1]
uint32[] measure_counts                # answers each point rests on
string[] withdrawn                     # query ids of this run whose answers were withdrawn
string[] requery_ids                   # the id each one's pair is asked again as (same order)
bool done                              # the run is over: `theta` is the final controller
string summary_path                    # the run's summary.json ("" until done, or none written)
