# detector: YOLO-style ONNX detector (ros2 run semantic_vtr detector --ros-args --params-file
# config/detector.yaml -p model_path:=/path/to/model.onnx)
detector:
  ros__parameters:
    model_path: ""             # empty: $SEMANTIC_VTR_MODEL or ../shared/models/yolox_nano/yolox_nano.onnx
    layout: auto               # auto | yolox | yolov5 | yolov8 | fastestdet
    score_threshold: 0.3
    nms_iou: 0.45
    num_threads: 1
    parallel_inferences: 1     # of an image's tiles + 1 inferences, how many at once (1: in turn;
                               # the graph in lockstep runs 2: nothing else runs meanwhile)
    niceness: 10               # the thread spinning the node yields the CPU to SLAM and the
                               # follower (0: as any other thread)
    tiles: 3                   # > 1: also detect in that many crops (far objects, but more false
                               # ones: docs/benchmarks.md, bench mapping); tiles + 1 inferences;
                               # 0: the whole image only (teach and repeat alike)
    class_names_file: ""       # empty: config/coco80.txt
    class_filter_file: ""      # empty: config/indoor_classes.yaml; "none": keep every class
    image_transport: auto      # auto (the first of camera/image_raw, .../compressed to deliver) | raw | compressed
    publish_debug_image: false
    autostart: true
