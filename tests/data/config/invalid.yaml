case: broken
aircraft:
  name: [unclosed
  wing_area_m2: 91.04
