# One finished episode as the plant ran it, published once on /plant/episode after its last step.
# A learner collects a trajectory from this one message instead of 2N state and control callbacks.
std_msgs/Header header     # stamp: plant (sim) time of the final state x_N
uint32 episode_id          # episode (set by /plant/reset)
string purpose             # the purpose given to /plant/reset
uint32 nx                  # state dimension
uint32 nu                  # input dimension
uint32 steps               # N: x has (N+1)*nx values, u has N*nu values, theta_versions N values
float64[] x                # states x_0..x_N, row-major ((N+1) x nx)
float64[] u                # inputs applied u_0..u_{N-1} (saturated to the box), row-major (N x nu)
uint32[] theta_versions    # theta version of the Control behind each applied input (0: none)
uint32 missed_controls     # realtime mode: steps that held the previous input
