# Planner statistics of one epoch.
# header.stamp: the capture time of the map planned on; header.frame_id: empty (statistics
# have no place; the grid and the path are in map).
std_msgs/Header header
uint32 epoch
# Weight of the planned path on the received graph: the sum over its vertices of the cost
# c = (kappa / tau)^2 (eq. 1; a blocked cell costs 100 (kappa / tau_min)^2), in the cost's own
# unit, in which a cell of tau = 1 costs kappa^2. Not a length: path_length counts the cells.
float64 path_weight
# Cells on the path (one grid cell is cell_px * metres_per_pixel metres a side).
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
