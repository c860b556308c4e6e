/**:
  ros__parameters:
    # the pilot starts idle and publishes nothing until it is given a goal (fish pilot ...);
    # the tank comes from the robot file (fish up --robot). Gains: see `fish-pilot --help`
    # and the docs' pilot guide (docs/guides/pilot.md).
    pose_source: head_pose
