"""ROS 2 node: the simulated wireless uplink between the UAVs and the UGV."""
