# The simulated rig: a pybullet xArm-like arm with a pusher, an eye-in-hand RGB-D camera with
# RealSense D435-like intrinsics, and one object on the table. Base frame = table frame here,
# with the table surface at z = 0. Units: metres, m/s, degrees where the key says _deg.
camera:
  type: sim
  width: 640
  height: 480
  fps: 30
  fx: 615.0
  fy: 615.0
  mount: arm            # eye in hand: T_mount_camera is the camera's pose in the tool frame
  T_mount_camera:
    xyz: [0.07, 0.0, -0.10]   # 7 cm beside the pusher, 10 cm up its axis
    rpy_deg: [0.0, 0.0, 90.0]
  depth_noise_at_1m: 0.001    # ~D435 at 640x480: 1 mm at 1 m, growing with depth squared
  dropout: 0.005
  settle_s: 0.2         # a frame counts once the arm has been still this long
  frame_queue: 1        # frames captured while the arm moves wait in the stream, as on a D435
  faults:
    timeout_after_frames: null
    drop_every: null

pusher:
  type: sim
  home:
    xyz: [0.30, 0.0, 0.25]
    yaw_deg: 0.0
  travel_speed: 0.05
  tool_length: 0.12
  tip_radius: 0.00475   # the pusher sphere (SimPush's 0.95 cm pusher)
  tip_length: 0.09      # the camera, 10 cm up the pusher, is the tool's next-lowest part
  faults:
    error_at_push: null
    error_code: 31
    estop_at_push: null

safety:
  workspace_min: [0.20, -0.25, 0.0]
  workspace_max: [0.60, 0.25, 0.30]
  table_z: 0.0
  table_clearance: 0.008      # the pusher tip's centre never goes below 8 mm above the table
  max_speed: 0.10
  max_push_length: 0.10
  object_clearance: 0.02      # the tool stays 2 cm above the object's measured top

scene:
  shape: rect_10x8
  pose: [0.42, 0.0, 0.0]      # x, y (m), yaw (deg) on the table
  mass: 0.2
  surface_friction: 0.5
  contact_friction: 0.5
  height: 0.02                # the object's extrusion (m)
  # Further objects on the table (none by default): clutter for perception to find and for the
  # pushed object to run into. Each is a library `shape` or a `polygon` file, at `pose`, with
  # `height` (m, default 0.02, at least 0.01) and `mass` (kg, default 0.2); footprints must not
  # overlap. Uncomment to try:
  # others:
  #   - shape: circle_7
  #     pose: [0.42, 0.13, 0.0]
  #   - shape: l_shape_12x9
  #     pose: [0.32, -0.13, 30.0]
  #     height: 0.03
  #     mass: 0.1
