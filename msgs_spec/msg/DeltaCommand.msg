# UGV -> UAV: keep ratio to use from the next epoch on.
# header.stamp: the capture time of the map it was computed from; header.frame_id: empty (a
# command has no place).
std_msgs/Header header
uint16 uav_id
# Epoch the command was computed in; it applies to epoch + 1.
uint32 epoch
float32 delta
# Tile importance Psi_k (sum of local betweenness centrality over the tile, eq. 17).
float32 psi
