"""Vehicle simulator on nonplanar road surfaces (ROS-free core) and its ROS 2 nodes (``nodes``).

Core modules: :mod:`.params` (SimParams, TireParams), :mod:`.tire` (Magic Formula), :mod:`.model`
(Simulator, State, Inputs, SimOutputs), :mod:`.driver` (Driver, DriverParams), :mod:`.loc`
(loss-of-control detection), :mod:`.scenario` (closed-loop runner and CLI). None imports rclpy.
"""
