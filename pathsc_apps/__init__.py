"""Applications: what people run, built on the libraries below them.

Layers, top to bottom (``tests/test_architecture.py`` checks them with import-linter):

* :mod:`pathsc_apps` (this package): training, calibration, evaluation and its report,
  benchmarks (``experiments``), and the system as a whole (``system``: the launcher, the
  in-process composition of every node, the demo, the ROS check, the system benchmark and the
  bag tools). Applications may import everything.
* the four node packages (``uav_encoder_node``, ``channel_sim_node``, ``ugv_decoder_node``,
  ``ugv_planner_node``): one node each; they import the nodes' library and the algorithms,
  never each other.
* :mod:`pathsc_ros`: the nodes' own library (environment, node support, QoS, conversions,
  packets, bags).
* :mod:`pathsc`: the algorithms, with no ROS at all.
"""
