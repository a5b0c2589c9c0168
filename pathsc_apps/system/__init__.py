"""The system as a whole: node composition, launcher, demo, ROS check, system bench, bag tools.

Composition lives here, above the nodes it composes, so that no node package imports it.
"""
