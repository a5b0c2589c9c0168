# Planner statistics of one epoch.
std_msgs/Header header
uint32 epoch
# Weight of the planned path on the received graph.
float64 path_weight
uint32 path_length

# Compute times of the epoch, milliseconds.
float32 traversability_ms
float32 graph_ms
float32 dijkstra_ms
float32 allocation_ms
# Sum of the four: the UGV computation of Table I.
float32 ugv_ms

# Per-UAV allocation, indexed by uav_id.
float32[] delta
float32[] psi

# Bits received in this epoch, side information included, and the complex channel uses they
# took on the air.
uint64 data_volume_bits
uint64 channel_uses
uint16 tiles_received
uint16 tiles_missing
float32 airtime_s

# Counters of dropped or clamped input, for diagnostics.
uint32 dropped_messages
