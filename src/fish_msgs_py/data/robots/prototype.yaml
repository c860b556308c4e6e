# The robot fish of the paper (section IV-D): a rigid head, four body links and a tail fin,
# five servos. The default robot of every node and tool of the suite (fish_msgs_py.robot).
#   links:   head first. length_m: full length; mass_kg; height_m: the ellipse semi-axis
#            normal to the swimming plane (the paper's a); width_m: the in-plane one (b)
#   joints:  one per link behind the head, head to tail (joint_1 joins head and link_1)
#   markers: the two head markers, on the head's axis and centred on it (the tracker)
#   body_markers: markers of a third colour on the midline at the joints and the tail tip
#            (the tracker's measured joint angles; the virtual camera draws them). They must
#            not touch the rear head marker: 0.0575 - 0.04 - 0.012 = 5.5 mm are free at joint_1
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
body_markers:
  radius_m: 0.005
  points: [joint_1, joint_2, joint_3, joint_4, joint_5, tail_tip]
tank: {length_m: 3.0, width_m: 2.0}
