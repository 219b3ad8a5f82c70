# The default simulated world: a lab of 8 x 6 m like the paper's, 19 objects of the indoor
# classes (6 chairs, 3 plants, 3 TVs, 3 bottles, a couch, a teddy bear, a laptop, a clock).
# Poses: x, y [m] (room centred on the origin, x east, y north), yaw_deg = where the front faces.
name: lab
seed: 7
room: {size: [8.0, 6.0], wall_height: 2.8, texture_seed: 3}
camera: {width: 640, height: 360, fx: 264.5, height_m: 0.45, rate_hz: 10.0, jpeg_quality: 85}
robot: {}
objects:
  # south wall, facing north
  - {name: chair_s1,    model: chair2,        x: -2.6, y: -2.55, yaw_deg: 90}
  - {name: plant_s,     model: plant,         x: -1.1, y: -2.55, yaw_deg: 90}
  - {name: tv_s,        model: wall_flat_tv,  x:  0.6, y: -2.92, yaw_deg: 90, z: 0.65}
  - {name: chair_s2,    model: chair,         x:  2.1, y: -2.55, yaw_deg: 100}
  - {name: bottle_s,    model: red_wine,      x:  3.0, y: -2.65, yaw_deg: 90}
  # east wall, facing west
  - {name: tv_e,        model: wall_flat_tv,  x:  3.92, y: -1.2, yaw_deg: 180, z: 0.65}
  - {name: sofa_e,      model: burlap_sofa,   x:  3.45, y:  0.5, yaw_deg: 180}
  - {name: teddy_e,     model: teddy_bear,    x:  3.6,  y:  1.9, yaw_deg: 200}
  # north wall, facing south
  - {name: chair_n1,    model: plastic_chair, x:  2.5, y:  2.55, yaw_deg: -90}
  - {name: plant_n,     model: spider_plant,  x:  1.3, y:  2.6,  yaw_deg: -90}
  - {name: tv_n,        model: wall_flat_tv,  x:  0.0, y:  2.9,  yaw_deg: -90, z: 0.55}
  - {name: chair_n2,    model: chair4,        x: -1.2, y:  2.55, yaw_deg: -80}
  - {name: bottle_n,    model: wine_bottle,   x: -2.2, y:  2.65, yaw_deg: -90}
  - {name: clock_n,     model: alarm_clock,   x: -3.0, y:  2.7,  yaw_deg: -90}
  # west wall, facing east
  - {name: chair_w1,    model: chair2,        x: -3.6, y:  1.2, yaw_deg: 0}
  - {name: plant_w,     model: plant,         x: -3.55, y: -0.4, yaw_deg: 0}
  - {name: laptop_w,    model: laptop,        x: -3.65, y: -1.8, yaw_deg: 0}
  # middle of the room
  - {name: chair_m,     model: chair,         x:  0.3, y:  0.0, yaw_deg: -90}
  - {name: bottle_m,    model: red_wine,      x: -0.9, y:  0.1, yaw_deg: 0}
props:
  # scenery that is not a map object: the TV cabinet and a shelf
  - {x: 3.7, y: -1.2, size: [0.45, 1.1, 0.45], yaw_deg: 0}
  - {x: 0.6, y: -2.75, size: [1.1, 0.45, 0.45], yaw_deg: 0}
  - {x: -3.8, y: -1.1, size: [0.35, 1.0, 1.2], yaw_deg: 0, rgba: [0.6, 0.6, 0.62, 1]}
teach:
  # 9.2 m with three turns; the scripted operator drives it at speed_mps on ground truth
  start_yaw_deg: 0
  speed_mps: 0.3
  waypoints: [[-2.5, -1.5], [1.0, -1.5], [2.2, 0.0], [1.0, 1.4], [-1.0, 1.4]]
repeat:
  # [x, y, yaw_deg]: 0.5-4 m from the path, headings 0-180 deg off (most > 90 deg), as the paper
  forward:
    - [-2.0, -0.8, 180]
    - [-3.0, -2.2, 135]
    - [-1.2,  0.0, -30]
    - [ 0.0, -0.5, 160]
    - [-3.2,  0.5, -90]
    - [-1.4, -2.1, 100]
    - [-2.8, -1.0, 150]
    - [ 0.6,  0.5, -120]
    - [-0.5, -2.2, 170]
    - [-3.1, -0.2, 60]
  backward:
    - [-1.5,  0.6, 180]
    - [-2.2,  2.0, 160]
    - [ 0.2,  2.2, -120]
    - [-0.5,  0.5, -160]
    - [-2.8,  1.0, 150]
    - [ 0.5,  0.8, 120]
    - [-1.8,  2.4, -150]
# the variant with 5 objects moved to new places: name: [x, y, yaw_deg]
moved_objects:
  chair_s1: [-1.8, -2.55, 70]
  plant_n:  [ 2.0,  2.6, -90]
  bottle_m: [-0.4, -0.5, 0]
  chair_n2: [-2.0,  2.5, -110]
  teddy_e:  [ 3.6,  1.2, 180]
