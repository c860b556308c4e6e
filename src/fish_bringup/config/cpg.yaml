/**:
  ros__parameters:
    motion: cruising_straight
    control_rate: 50.0
