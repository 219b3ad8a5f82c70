# relocalizer: repeat semantic map -> teach map (ros2 run semantic_vtr relocalizer --ros-args
# --params-file config/relocalizer.yaml -p teach_map:=route.json)
relocalizer:
  ros__parameters:
    teach_map: ""               # the teach-map file written by the mapper in teach mode
    method: robust              # robust | paper (the published best-pair baseline)
    inlier_threshold_rel: 0.10  # inlier distance as a fraction of the teach map's size
    min_inliers: 4
    min_labels: 2               # the agreeing objects must not all be of one label (chairs permute)
    max_hypotheses: 600
    teach_frame_id: teach_map
