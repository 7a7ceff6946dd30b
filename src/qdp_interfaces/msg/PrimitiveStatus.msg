# State and outcome of one primitive goal.

# Values of state.
uint8 ACCEPTED=0  # goal valid, queued for execution
uint8 REJECTED=1  # goal invalid (e.g. outside the workspace); reason says why; nothing moved
uint8 RUNNING=2  # primitive executing; progress is meaningful
uint8 SUCCEEDED=3  # primitive ran to the end; coverage_* and tracking_* are filled
uint8 FAILED=4  # primitive started but did not finish (e.g. cloth exploded, cancelled); reason says why

# stamp: when this status was produced; frame_id: the world frame of the goal.
std_msgs/Header header
# The PrimitiveGoal.goal_id this status is about.
string goal_id
# One of the constants above.
uint8 state
# Why the goal was rejected or failed, human-readable; empty otherwise.
string reason
# Fraction of the primitive done, 0..1.
float32 progress
# Cloth coverage before the primitive, as a fraction of the flat cloth's area (0..1).
float64 coverage_before
# Cloth coverage after the primitive, as a fraction of the flat cloth's area (0..1).
float64 coverage_after
# RMS distance between commanded and measured end-effector position over the motion [m].
float64 tracking_rms_m
# Largest distance between commanded and measured end-effector position over the motion [m].
float64 tracking_max_m
# True if the cloth was held from pick to release.
bool grasp_success
