# road_map_node parameters (every key is declared with a descriptor in nodes/road_map_node.py).
/**/road_map_node:
  ros__parameters:
    road: uturn
    road_params: ""
    lookahead: 150.0
    lookbehind: 10.0
    resolution_s: 1.0
    resolution_y: 0.5
    half_width: 6.0
    map_resolution_s: 2.0
    rate_hz: 10.0
    odom_timeout: 0.5
    sample_window: 0.02   # [s] on sim time read odom only this long before a patch is due (0: every message)
    frame_id: map
