# An eel-like robot: a head and eight slender body links of equal length, eight servos, in
# a longer tank. The paper's closing paragraph: the general kinematic model fits other
# rhythmic robots; this file shows that every part of the suite takes another body as it is.
name: eel
links:
  - {name: head,   length_m: 0.100, mass_kg: 0.15, height_m: 0.030, width_m: 0.030}
  - {name: link_1, length_m: 0.070, mass_kg: 0.09, height_m: 0.030, width_m: 0.025}
  - {name: link_2, length_m: 0.070, mass_kg: 0.09, height_m: 0.030, width_m: 0.025}
  - {name: link_3, length_m: 0.070, mass_kg: 0.08, height_m: 0.028, width_m: 0.022}
  - {name: link_4, length_m: 0.070, mass_kg: 0.08, height_m: 0.028, width_m: 0.022}
  - {name: link_5, length_m: 0.070, mass_kg: 0.07, height_m: 0.026, width_m: 0.020}
  - {name: link_6, length_m: 0.070, mass_kg: 0.06, height_m: 0.024, width_m: 0.018}
  - {name: link_7, length_m: 0.070, mass_kg: 0.05, height_m: 0.022, width_m: 0.015}
  - {name: tail,   length_m: 0.080, mass_kg: 0.01, height_m: 0.030, width_m: 0.004}
markers: {distance_m: 0.06, radius_m: 0.01}
body_markers:
  radius_m: 0.005
  points: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6, joint_7, joint_8, tail_tip]
tank: {length_m: 4.0, width_m: 2.0}
