# The cloth's coverage as the camera sees it: the paper's C(s) / C_max "based on the image pixels", measured by
# policy_node on one colour and depth pair (the policy's view, the arm shown as bare table). What a real cell has
# in place of the simulator's ground truth (EpisodeState.coverage).

# stamp: the colour image's stamp; frame_id: the colour camera's frame.
std_msgs/Header header
# C(s) / C_max: the cloth's table area in the image over the flat cloth's area (0..1, a little more when the
# cloth is spread beyond its rest shape).
float64 coverage
# C(s): the table area the cloth pixels cover [m^2].
float64 covered_area_m2
# C_max: the flat cloth's area [m^2] (policy_node's cloth_flat_area_m2, or the episode's cloth size).
float64 flat_area_m2
