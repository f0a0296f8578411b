"""rosbag2 (Jazzy, MCAP storage) bags: writing, reading, recovery, time series and tools.

Generic: nothing twin-specific; the ``llrr bag`` front end (:mod:`llrr_sim.cli.bag`) adds the
twin's reading of a bag (:mod:`llrr_sim.analysis`) for ``plot`` and ``export``.
File work lives here as plain functions and small classes; the recorder and replay nodes in
:mod:`llrr_sim.nodes` only wrap them. Nothing in this package imports rclpy at module level.
"""
