# `robot-server run policy=CKPT robot=sim task=drawer_open episodes=10` (robot_server.runner).
defaults:
  - _self_

policy: ???             # a policy-train checkpoint (best.pt / last.pt)
robot: sim              # robot_server.registry: sim (the MuJoCo Stretch of `sim`) | stretch (stretch_body)
camera: auto            # auto (sim: the wrist render, stretch: record3d) | sim | record3d | replay (camera_file)
camera_file: null       # the .r3d played back when camera=replay
camera_device: 0        # record3d: index of the connected iPhone
camera_reconnect_s: 30  # a phone that stops streaming (unplugged, locked) is waited for this long, then the run ends
robot_model: stretch3   # stretch3 (SG3 + D405; the simulated Stretch) | stretch2 (Dex Wrist, standard gripper): URDF and mount variant
mount: null             # the phone's measured pose: mount.json from `robot-server calibrate-mount`; null: the variant's design
task: drawer_open       # sim task (sim-stick tasks lists them); with the real robot: a label for the logs
seed: null              # sim scene seed; null: the scene the policy's demonstrations were recorded in
home: null              # sim numbered home (sim.homes; held out: EVAL_HOMES 1000-1019); null: one the policy was taught in, or the seed's scene
episodes: 10            # cycling through the robot's starts (sim: sim.robot_env.EVAL_STARTS; stretch: start_offsets)
first_start: 0
interactive: false      # true: keyboard commands (home, start I, step, run N, stop, status, quit)
gripper_threshold: null # null: the checkpoint's
device: cpu             # where the policy runs (cpu | cuda)
policy_backend: auto    # auto (the fastest policy-quantize measured within bound, else onnx, else torch) | torch | onnx | onnx-int8 | torch-bf16
threads: 2              # torch CPU threads for inference
rgb_size: [640, 480]    # sim camera render size (the iPhone's 4:3 landscape)
sim_depth_faults: null  # null | lidar | reflective: corrupt the sim camera's depth (robustness checks)
sim_conditions: null    # null (nominal) | 'another day' conditions, e.g. lighting+mount@0.5 (sim.conditions)
sim_draw: 0             # which draw of those conditions (a day)

remote:                 # run the policy on another computer (robot-server serve-policy there)
  host: null            # null: in this process
  port: 5555
  timeout_s: 1.0        # no valid action within this -> the robot holds
  # the token comes from $DOBBE_POLICY_TOKEN (never on the command line, where `ps` shows it)

safety:                 # robot_server.safety.SafetyConfig
  max_translation_m: 0.05
  max_rotation_deg: 20.0
  max_steps: 40
  max_frame_age_s: 0.5
  max_command_age_s: 2.0
  max_ik_position_error_m: 0.01
  max_ik_rotation_error_deg: 5.0
  max_rejected_in_a_row: 3
  max_blocked_in_a_row: 3   # commanded moves in a row that do not arrive: the episode ends as `blocked`
  move_timeout_s: 5.0

stretch:                # robot=stretch only (robot_server.robots.stretch.StretchBodyConfig)
  home: {lift: 0.8, arm: 0.05, wrist_yaw: 0.0, wrist_pitch: 0.0, wrist_roll: 0.0, gripper: 0.3}
  start_offsets: [[0.0, 0.0]]  # episode starts: [lateral m (base), height m (lift)] from home, cycled
  gripper_closed_pct: -35.0    # stretch_gripper pct of "closed" (the original's tight squeeze); open = 0.3 rad
  tolerance:                   # arrival: metres (base, lift, arm), radians (wrist); the pitch sags under the phone
    position_m: 0.008
    angle_rad: 0.03
    per_joint: {wrist_pitch: 0.1}
  release_on_close: false      # true: stretch_body's stop() turns the gripper's torque off (drops what it holds)

record: true            # write every episode (.r3d + .json) under log_dir
view: null              # rerun: each step to a Rerun viewer running here (`rerun`), else episode_NNN.rrd in log_dir
log_dir: runs/robot/${now:%Y-%m-%d_%H-%M-%S}

hydra:
  run:
    dir: ${log_dir}
  output_subdir: .hydra
  job:
    chdir: false
