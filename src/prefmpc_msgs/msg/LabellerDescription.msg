# Who answers the preference queries, as it describes itself (a Labeller's describe()): published
# by the oracle and by the human node on /prefmpc/labeller (reliable, transient-local, depth 1).
# The labelling page draws the settling band of this description, and none when it has none.
std_msgs/Header header
string name                            # the labeller, e.g. "paper", "human"
string summary                         # one line on how it answers
string band_kind                       # "norm": ||y||_2 <= eps; "per_output": |y_i| <= eps; "": none
float64 band_eps                       # the band's eps [output units] (band_kind not "")
string band_caption                    # the band's caption for a plot
