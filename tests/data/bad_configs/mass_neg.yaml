camera:
  T_mount_camera:
    rpy_deg:
    - 0.0
    - 0.0
    - 90.0
    xyz:
    - 0.07
    - 0.0
    - -0.1
  depth_noise_at_1m: 0.001
  dropout: 0.005
  faults:
    drop_every: null
    timeout_after_frames: null
  fps: 30
  fx: 615.0
  fy: 615.0
  height: 480
  mount: arm
  type: sim
  width: 640
pusher:
  faults:
    error_at_push: null
    error_code: 31
    estop_at_push: null
  home:
    xyz:
    - 0.3
    - 0.0
    - 0.25
    yaw_deg: 0.0
  tool_length: 0.12
  travel_speed: 0.05
  type: sim
safety:
  max_push_length: 0.1
  max_speed: 0.1
  table_clearance: 0.008
  table_z: 0.0
  workspace_max:
  - 0.6
  - 0.25
  - 0.3
  workspace_min:
  - 0.2
  - -0.25
  - 0.0
scene:
  contact_friction: 0.5
  mass: -1.0
  pose:
  - 0.42
  - 0.0
  - 0.0
  shape: rect_10x8
  surface_friction: 0.5
