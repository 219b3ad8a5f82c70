# turtlebot_sim: the simulated TurtleBot2 (ros2 run semantic_vtr turtlebot_sim --ros-args
# --params-file config/turtlebot_sim.yaml); run the rest of the graph with use_sim_time:=true
turtlebot_sim:
  ros__parameters:
    scenario: lab              # config/scenario_<name>.yaml or a path
    start: teach               # teach | fwd01..fwd10 | bwd01..bwd07 | moved_fwd01.. | "x,y,yaw_deg"
    real_time_factor: 1.0      # 0: as fast as possible
    compressed: false          # publish camera/image_raw/compressed (JPEG) instead of raw bgr8
    ground_truth_detections: true
    seed: 0
    camera_frame_id: camera_optical_frame
    publish_tf: true           # /tf odom -> base_link, /tf_static base_link -> camera_frame_id
    drive_teach_route: false   # true: a scripted operator drives the teach route (cmd_vel ignored)
    lockstep: false            # true: the bringup's lockstep driver steps it (no timing thread)
    max_skipped_frames: 1      # at a real-time factor: the clock goes on past up to this many camera instants in a row while a render is late (those frames skipped), then waits for the renderer; 0: it always waits
