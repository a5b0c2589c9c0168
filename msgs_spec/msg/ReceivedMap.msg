# UGV decoder -> planner: the stitched map of one epoch and what it is made of.
# header.stamp: the newest capture time of its tiles; header.frame_id: map (the image's rows
# run north to south, its columns west to east; one pixel is metres_per_pixel metres).
std_msgs/Header header
uint32 epoch
sensor_msgs/Image image
# Per UAV (index = uav_id): did its tile arrive decodable, and with which keep ratio.
bool[] tile_received
float32[] delta
# The obstacle hints of the tiles that arrived (pathsc.traversability.hints), concatenated in
# UAV order; obstacle_hint_lengths[k] is UAV k's length in bytes (0: none). Both empty when no
# UAV sent hints.
uint8[] obstacle_hints
uint32[] obstacle_hint_lengths
# Bits received in this epoch (side information included: the data volume of Table I), the
# complex channel uses they took on the air, and their airtime (channel uses / bandwidth).
uint64 data_volume_bits
uint64 channel_uses
float32 airtime_s
# All n² tiles arrived before the timeout.
bool complete
# The codec, channel model and SNR the tiles crossed (for the planner's perturbation model).
string codec
string channel_model
float32 snr_db
