/**:
  ros__parameters:
    # the marker layout and the tank come from the robot file (fish up --robot)
    position: midpoint
