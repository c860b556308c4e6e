# The robot fish of the paper (section IV-D): a rigid head, four body links and a tail fin,
# five servos. The default robot of every node and tool of the suite (fish_msgs_py.robot).
#   links:   head first. length_m: full length; mass_kg; height_m: the ellipse semi-axis
#            normal to the swimming plane (the paper's a); width_m: the in-plane one (b)
#   joints:  one per link behind the head, head to tail (joint_1 joins head and link_1)
#   markers: the two head markers, on the head's axis and centred on it (the tracker)
#   tank:    the tank's inside extent along x and y of the `tank` frame
name: prototype
links:
  - {name: head,   length_m: 0.115, mass_kg: 0.20, height_m: 0.045, width_m: 0.040}
  - {name: link_1, length_m: 0.080, mass_kg: 0.16, height_m: 0.045, width_m: 0.040}
  - {name: link_2, length_m: 0.080, mass_kg: 0.16, height_m: 0.045, width_m: 0.040}
  - {name: link_3, length_m: 0.080, mass_kg: 0.16, height_m: 0.045, width_m: 0.040}
  - {name: link_4, length_m: 0.080, mass_kg: 0.16, height_m: 0.045, width_m: 0.040}
  - {name: tail,   length_m: 0.110, mass_kg: 0.01, height_m: 0.045, width_m: 0.005}
joints: [joint_1, joint_2, joint_3, joint_4, joint_5]
markers: {distance_m: 0.08, radius_m: 0.012}
tank: {length_m: 3.0, width_m: 2.0}
