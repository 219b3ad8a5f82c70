# semantic_mapper: objects lifted to 3D and fused (ros2 run semantic_vtr semantic_mapper --ros-args
# --params-file config/semantic_mapper.yaml -p mode:=teach -p map_path:=route.json)
semantic_mapper:
  ros__parameters:
    mode: repeat                # teach: write map_path on ~/save_map and on shutdown
    map_path: teach_map.json
    lifting: robust             # robust | paper (the published upper-middle rule, unique labels)
    unique_labels_only: false
    promote_after: 3            # sightings before an object enters the map
    publish_hz: 2.0
    map_frame_id: slam_map
    camera_height_m: 0.45       # > 0: live-map scale from the floor until slam/scale (odometry)
