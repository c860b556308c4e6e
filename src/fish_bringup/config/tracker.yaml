/**:
  ros__parameters:
    marker_distance_m: 0.08
    position: midpoint
