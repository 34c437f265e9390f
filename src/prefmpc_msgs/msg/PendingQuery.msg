# A preference query waiting for a person: one entry of PendingSet, which the human node publishes
# on /prefmpc/pending whenever the pending set changes.
std_msgs/Header header                 # stamp: when the query was received
string query_id                        # unique id; answer it with /prefmpc/answer
prefmpc_msgs/Trajectory first          # trajectory shown first (left)
prefmpc_msgs/Trajectory second         # trajectory shown second (right)
uint32 pending_count                   # number of queries pending, this one included
uint32 answered_count                  # number of queries answered so far in this run
bool waiting                           # a Compare request of this node's session waits for it;
                                       # false: replayed from the store after a restart, whoever
                                       # asked it must ask again to get the answer
