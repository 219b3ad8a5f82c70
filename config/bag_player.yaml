# bag_player: replay a recorded MCAP bag onto DDS (ros2 run semantic_vtr bag_player --ros-args
# --params-file config/bag_player.yaml -p bag:=bags/teach_lab.mcap)
bag_player:
  ros__parameters:
    bag: ""                     # .mcap file or rosbag2 directory
    topics: [""]                # empty: every topic of the bag
    rate: 1.0                   # playback speed factor
    start_offset_s: 0.0         # skip this much bag time [s]
    loop: false
    publish_clock: true         # /clock with the bag time: run the graph with use_sim_time
    clock_hz: 100.0             # /clock rate between messages [Hz]
    reliability: reliable       # reliable publishers match sensor-data (best-effort) subscribers too
    queue_depth: 10
    wait_for_subscribers_s: 0.0
    shutdown_when_done: false
