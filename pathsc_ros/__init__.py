"""ROS 2 glue shared by the Path-SC nodes: process environment, message conversions, QoS.

Algorithms live in :mod:`pathsc`; this package only adapts them to rclpy and pathsc_msgs.
"""
