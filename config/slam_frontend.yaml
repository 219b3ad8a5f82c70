# slam_frontend: monocular SLAM (ros2 run semantic_vtr slam_frontend --ros-args
# --params-file config/slam_frontend.yaml)
slam_frontend:
  ros__parameters:
    image_transport: auto      # auto (the first of camera/image_raw, .../compressed to deliver) | raw | compressed
    map_frame_id: slam_map
    image_queue_depth: 2       # images waiting while SLAM is busy: few = fresh poses, more = fewer drops
    keyframe_adjustment: background  # a keyframe's bundle adjustment beside the next frames | inline (before them)
    max_features: 500
    odometry_bridge_after_frames: 20  # lost this long with odometry: go on dead-reckoned, same map (0: never)
    # the camera on the base (the same in every node's file)
    camera_forward_m: 0.10     # optical centre ahead of base_link: odometry gives the camera's path
    camera_height_m: 0.45      # above the floor: slam/free_ahead counts what stands 0.15 m above it (0: unknown)
    camera_pitch_deg: 0.0      # positive: looking down; 0 for a level camera on a ground robot
    # intrinsics when no camera_info is published (all zero: wait for camera_info)
    fx: 0.0
    fy: 0.0
    cx: 0.0
    cy: 0.0
    width: 0
    height: 0
