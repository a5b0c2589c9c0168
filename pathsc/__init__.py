"""Path-SC core library: maps, traversability, planning, δ allocation, codecs, channels, metrics.

ROS-free by design (never imports rclpy), so every algorithm can be tested and swept
without a DDS participant.
"""
