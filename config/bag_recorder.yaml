# bag_recorder: record the graph's topics into an MCAP bag (ros2 run semantic_vtr bag_recorder
# --ros-args --params-file config/bag_recorder.yaml -p bag:=run.mcap); semantic-vtr teach/repeat
# --record BAG start it beside the graph
bag_recorder:
  ros__parameters:
    bag: ""                     # the .mcap file to write (required)
    # each once it has a publisher; add /camera/image_raw(/compressed) to record the images
    topics: [/tf, /tf_static, /clock, /odom, /cmd_vel, /ground_truth/pose, /camera/camera_info,
             /detections, /detections/vision, /slam/pose, /slam/keyframes, /slam/status,
             /semantic_map, /semantic_map/objects, /semantic_map/markers, /vtr/relocalization,
             /vtr/pose, /vtr/base_pose, /vtr/route, /vtr/objects, /vtr/map_markers, /vtr/goal,
             /vtr/status]
    discovery_period_s: 0.2     # how often to look for publishers of the topics not yet recorded
    queue_depth: 100
