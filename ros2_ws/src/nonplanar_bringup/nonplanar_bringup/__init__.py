"""The wiring of nonplanar-safety: which nodes run, with which parameters, in which processes.

:mod:`.graph` describes the graphs (the closed-loop demo, the safety stack alone) as data;
:mod:`.graph_runtime` runs a graph in one process; :mod:`.launcher` is ``nonplanar-launch`` and
``graph_container`` (the PyPI stand-in for ros2 launch and component containers); :mod:`.demo` is
``nonplanar-demo`` (the paper's cases, recorded and plotted); :mod:`.launch_support` builds the launch
files' actions; :mod:`.nodes.foxglove_node` bridges the topics to Foxglove. The launch files in ``launch/``
start the same graphs in a real ROS 2 install.
"""
