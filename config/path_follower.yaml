# path_follower: goal-point follower (ros2 run semantic_vtr path_follower --ros-args
# --params-file config/path_follower.yaml -r cmd_vel:=commands/velocity for kobuki_ros)
path_follower:
  ros__parameters:
    direction: forward          # forward | backward
    controller: pursuit         # pursuit (regulated pure pursuit) | paper (rotate, then drive)
    goal_spacing_m: 1.0
    max_linear_mps: 0.3         # the Kobuki allows 0.7
    max_angular_rps: 1.2        # the Kobuki allows pi
    arrival_tolerance_m: 0.03   # arrived within this of the end point (or once it is behind, within 0.12 m)
    heading_tolerance_deg: 2.0  # then aligned to the final heading within this
    stale_timeout_s: 0.5        # stop when the pose is older than this
    max_future_s: 0.2           # ... or stamped more than this ahead of the node clock
    align_on_odometry_s: 15.0   # the final turn on the spot goes on on the wheel odometry this long after the last pose while SLAM or the fix is lost (0: stop and search)
    recovery_after_s: 2.0       # relocalisation or SLAM tracking lost this long: search with the slow arc (< 0: stay stopped)
    recovery_max_s: 30.0        # then give up (zero velocity, GAVE_UP on vtr/status)
    initial_motion_max_s: 80.0  # the search motion before the first fix: a slow arc (radius 0.4 m),
    initial_motion_max_turns: 2.25  # turns of arc (in place: not counted), widening by initial_radius_growth_m per turn after the first
    initial_radius_growth_m: 0.3   # (within about 1.6 m of where it began: the start, or where it left to)
    initial_turn_feature_balance: 0.2  # the first turn toward where SLAM tracks more features (feature_balance on slam/status) beyond this, else left
    initial_flip_after_s: 3.0   # SLAM not tracking this long: turn the other way (once; 0: never)
    initial_leave_after_turns: 1.0  # then leave toward the most free room seen (free_ahead_m on slam/status; 0: never)
    initial_leave_max_m: 1.2    # ... for half that depth, at most this far; then the tight arc again
    hypothesis_max_m: 4.0       # the search drives to the route where a search hypothesis (vtr/pose_hypothesis) puts it, this near (0: never), to a keyframe of vtr/teach_path_relocalisable
    search_clearance_m: 0.5     # the search turns in place while SLAM sees something this near ahead (free_ahead_m)
    bump_back_off_m: 0.15       # a bumper press (bumper: std_msgs/UInt8, 1 right 2 centre 4 left): back off this far, turn away 45 deg
    bump_max: 8                 # at this many presses the repeat ends (GAVE_UP: blocked)
    object_clearance_m: 0.6     # the pursuit passes the teach map's objects (vtr/teach_objects) this far from their centres (0: off)
    control_hz: 20.0
    wait_for_tick: false        # true: what arrives at the last step's clock reading waits for the next tick (lockstep)
    min_confidence: 0.5         # a RELOCALISED fix of lower confidence (vtr/relocalization) is not acted on
    # the camera on the base (the same in every node's file)
    camera_forward_m: 0.10
    camera_height_m: 0.45
    camera_pitch_deg: 0.0
