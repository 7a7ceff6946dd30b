# How policy_node ended an episode: published once, when it stops sending goals (transient local, so a late
# subscriber and the recorder get it).

# Values of reason (qdp_policy.core.stop.STOP_REASONS).
string MAX_INTERACTIONS="max_interactions" # every interaction of the budget was made
string TARGET_COVERAGE="target_coverage" # a move brought the coverage to the target
string NO_GAIN_EXPECTED="no_gain_expected" # the greedy move's Q3 was below the threshold: no move is expected to help

# stamp: sim time of the decision to end; frame_id: empty.
std_msgs/Header header
# The episode (EpisodeState.episode_id) that ended.
string episode_id
# One of the constants above.
string reason
# The reason as a sentence, for people.
string detail
# Goals of the episode that ended (rejected ones included).
uint32 interactions
# Coverage at the start (the crumpled cloth), a fraction of the flat area (0..1).
float64 coverage_start
# Coverage after the last goal (the start's when no goal was sent), same units.
float64 coverage_final
# The greedy move's Q3 when the value rule ended the episode, in the training's scaled reward units; NaN otherwise.
float64 q_greedy
# The value rule's threshold; NaN when the rule is off.
float64 q_threshold
