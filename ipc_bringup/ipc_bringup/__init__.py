"""Bring-up of the IPC node graph: launcher, recorder, bag reader, benchmark, experiments.

Modules (each imports rclpy only inside the functions that talk to the graph):

* :mod:`ipc_bringup.graph`: the graph's options, node command lines, start and stop
  (:func:`~ipc_bringup.graph.run_graph`) and its topic table;
* :mod:`ipc_bringup.recorder`: the rosbag2 (MCAP) recorder of raw CDR;
* :mod:`ipc_bringup.bag_reader`: a lockstep run's bag back into the runner's arrays;
* :mod:`ipc_bringup.lockstep_bench`: the lockstep benchmark of the whole graph;
* :mod:`ipc_bringup.dds_round_trip`: the floor of a lockstep cycle (two processes, no work);
* :mod:`ipc_bringup.experiments`: the ROS backend of the experiments;
* :mod:`ipc_bringup.cli`: the launcher's command line (``ros2 run ipc_bringup ipc_launch``).
"""
