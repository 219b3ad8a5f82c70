# semantic_mapper: objects lifted to 3D and fused (ros2 run semantic_vtr semantic_mapper --ros-args
# --params-file config/semantic_mapper.yaml -p mode:=teach -p map_path:=route.json)
semantic_mapper:
  ros__parameters:
    mode: repeat                # teach: write map_path on ~/save_map and on shutdown
    map_path: teach_map.json
    checkpoint_s: 5.0           # teach: map_path also written (marked incomplete) this often
    lifting: robust             # robust | paper (the published upper-middle rule, unique labels)
    fusion: robust              # robust | paper (association by label and distance only)
    unique_labels_only: false
    promote_after: 3            # sightings before an object enters the map
    box_edge_px: 2.5            # 1 std dev of a detected box edge: each sighting's weight in fusion
    publish_hz: 2.0             # the live map (and the relocalisation) this often, in camera time
    map_frame_id: slam_map
    # the camera on the base (the same in every node's file)
    camera_forward_m: 0.10      # optical centre ahead of base_link
    camera_height_m: 0.45       # > 0: live-map scale from the floor until slam/scale (odometry)
    camera_pitch_deg: 0.0       # positive: looking down (the floor under the camera follows it)
