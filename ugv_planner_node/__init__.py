"""ROS 2 node: the UGV planner (traversability, Dijkstra, δ_k allocation, commands back)."""
