"""ROS 2 node: the UGV's decoder, which stitches each epoch's tiles into the global map."""
