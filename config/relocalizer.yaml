# relocalizer: repeat semantic map -> teach map (ros2 run semantic_vtr relocalizer --ros-args
# --params-file config/relocalizer.yaml -p teach_map:=route.json)
relocalizer:
  ros__parameters:
    teach_map: ""               # the teach-map file written by the mapper in teach mode
    method: robust              # robust | paper (the published best-pair baseline)
    inlier_threshold_metric_m: 0.3  # inlier distance when the teach map has a metric scale
    inlier_threshold_rel: 0.10  # ... else as a fraction of the teach map's size
    min_inliers: 4
    hypothesis_min_inliers: 3   # short of a fix, this many agreeing at as many places: a search hint (vtr/pose_hypothesis; 0: none)
    min_labels: 2               # fewer labels agreeing (chairs alone, which permute): the rival search
    one_label_margin: 2         # ... must find no distinct transform within this many objects
    one_label_min_confidence: 0.5  # ... and the fit's chance confidence must reach this
    max_hypotheses: 600
    teach_frame_id: teach_map
    # REP-105 frames in metres (the teach map made metric: map); see docs/architecture.md
    map_frame_id: map
    odom_frame_id: odom
    base_frame_id: base_link
    camera_frame_id: camera_optical_frame
    slam_frame_id: slam_map
    publish_tf: true            # /tf map -> odom and map -> slam_map while relocalised
    publish_odom_tf: false      # also odom -> base_link from odom (a base that does not publish it)
    publish_camera_tf: false    # also /tf_static base_link -> camera (no robot_state_publisher)
    transform_tolerance_s: 0.1  # map -> odom is stamped this long after its pose (as AMCL)
    map_relocalisation: background  # background (poses placed while a map is relocalised) | inline
    # the camera on the base (the same in every node's file)
    camera_forward_m: 0.10
    camera_height_m: 0.45
    camera_pitch_deg: 0.0
