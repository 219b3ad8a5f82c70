# path_follower: goal-point follower (ros2 run semantic_vtr path_follower --ros-args
# --params-file config/path_follower.yaml -r cmd_vel:=commands/velocity for kobuki_ros)
path_follower:
  ros__parameters:
    direction: forward          # forward | backward
    controller: pursuit         # pursuit (regulated pure pursuit) | paper (rotate, then drive)
    goal_spacing_m: 1.0
    max_linear_mps: 0.3         # the Kobuki allows 0.7
    max_angular_rps: 1.2        # the Kobuki allows pi
    stale_timeout_s: 0.5
    recovery_after_s: 2.0       # relocalisation lost this long: search with the slow arc (< 0: stay stopped)
    recovery_max_s: 30.0        # then give up (zero velocity, GAVE_UP on vtr/status)
    camera_forward_m: 0.10
    control_hz: 20.0
