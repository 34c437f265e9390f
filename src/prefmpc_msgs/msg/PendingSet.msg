# Every preference query waiting for a person, in one message: the human node publishes the whole
# set on /prefmpc/pending (reliable, transient-local, depth 1) at start and whenever it changes,
# so the latest message, the one a late subscriber gets, is the current state. No queries: none
# pending.
std_msgs/Header header                 # stamp: when the set changed (wall clock)
uint64 revision                        # 1 at the node's start, one more on each change
string session                         # new at every start of the node: a learner whose query was
                                       # sent to an earlier session knows that request is gone
prefmpc_msgs/PendingQuery[] queries    # the pending queries, oldest first
uint32 pending_count                   # number of queries pending (= len(queries))
uint32 answered_count                  # number of queries answered so far in this run
uint32 skip_count                      # number of skips so far (a skipped query may come back)
string[] answered_ids                  # the answered queries, oldest first, withdrawn ones left out
