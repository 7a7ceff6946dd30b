# One cloth primitive chosen by the policy, in the world frame.

# stamp: when the goal was decided; frame_id: the world frame that pick_world and place_world are in.
std_msgs/Header header
# Unique id of this goal; PrimitiveStatus.goal_id refers back to it.
string goal_id
# Which primitive to run: "pick_and_place" | "drag" | "dynamic".
string primitive
# Grasp point on the cloth, in header.frame_id [m].
geometry_msgs/Point pick_world
# Release point (pick_and_place, drag) or end of the arc (dynamic), in header.frame_id [m].
geometry_msgs/Point place_world
# Pick pixel column in the image the goal was decided on [px], -1 if none.
int32 pick_u
# Pick pixel row in that image [px], -1 if none.
int32 pick_v
# Place pixel column in that image [px], -1 if none.
int32 place_u
# Place pixel row in that image [px], -1 if none.
int32 place_v
# Height the grasped point is lifted to above the pick point [m]; pick_and_place only, else 0.
float64 lift_height_m
# Duration of the transport motion [s]; pick_and_place and drag only, else 0.
float64 duration_s
# Speed of the gripper at the middle of the arc [m/s]; dynamic only, else 0.
float64 mid_speed_mps
# Stamp of the image the goal was decided on (its header.stamp), to match goal and observation.
builtin_interfaces/Time image_stamp
