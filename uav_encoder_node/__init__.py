"""ROS 2 node: one UAV that photographs its tile each epoch and sends it encoded."""
