# A small, quick scenario for smoke tests and CI: the lab room with 10 objects, a 2.6 m teach
# route with one turn, one forward and one backward repeat start.
name: short
seed: 11
room: {size: [8.0, 6.0], wall_height: 2.8, texture_seed: 3}
camera: {width: 640, height: 360, fx: 264.5, height_m: 0.45, rate_hz: 10.0, jpeg_quality: 85}
objects:
  - {name: chair_a,  model: chair2,        x:  2.0, y: -1.6, yaw_deg: 150}
  - {name: plant_a,  model: plant,         x:  2.6, y:  0.2, yaw_deg: 180}
  - {name: chair_b,  model: chair,         x:  2.4, y:  1.5, yaw_deg: 200}
  - {name: tv_a,     model: wall_flat_tv,  x:  3.92, y: 0.9, yaw_deg: 180, z: 0.65}
  - {name: bottle_a, model: red_wine,      x:  1.2, y: -0.9, yaw_deg: 0}
  - {name: sofa_a,   model: burlap_sofa,   x:  3.45, y: -0.9, yaw_deg: 180}
  - {name: chair_c,  model: plastic_chair, x: -2.5, y:  1.2, yaw_deg: -30}
  - {name: plant_b,  model: spider_plant,  x: -2.2, y: -1.5, yaw_deg: 40}
  - {name: teddy_a,  model: teddy_bear,    x:  0.8, y:  2.4, yaw_deg: -90}
  - {name: chair_d,  model: chair4,        x: -0.5, y: -2.5, yaw_deg: 90}
teach:
  start_yaw_deg: 0
  speed_mps: 0.3
  waypoints: [[-1.0, 0.0], [0.6, 0.0], [1.0, 1.0]]
repeat:
  forward:
    - [-1.3, -0.6, 150]
  backward:
    - [0.2, 0.8, -30]
moved_objects:
  chair_a: [1.8, -2.0, 120]
