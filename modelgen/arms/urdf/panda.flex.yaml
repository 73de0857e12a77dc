# The Franka Panda (panda.urdf beside this file) with its two long links elastic, for
# `modelgen import-urdf panda.urdf --tip panda_link8 --flex panda.flex.yaml` (format: the
# docstring of modelgen/model/urdf.py). panda_link2 runs 0.316 m from the shoulder to the elbow
# (along its frame's -y), panda_link4 0.393 m from the elbow to the wrist: each is taken as an
# aluminium tube, outer diameter 40 mm, wall 1.5 mm, E = 70 GPa, G = 26 GPa:
#   I = pi/64 (D^4 - d^4) = 3.367e-8 m^4  ->  EI = E I = 2357 N m^2
#   J = 2 I               = 6.733e-8 m^4  ->  GJ = G J = 1751 N m^2 (no twist coordinate)
# over the distal part of each link (the proximal part is the joint housing). The links' masses
# and inertias stay rigid bodies where the URDF puts them; no extra tip mass.
elastic_links:
  panda_link2:
    elastic_length: 0.25          # m, of 0.316 m
    EI: 2357.0                    # N m^2, both bending directions
    GJ: 1751.0                    # N m^2
    deflections: [dy_link2, dz_link2]
  panda_link4:
    elastic_length: 0.30          # m, of 0.393 m
    EI: 2357.0
    GJ: 1751.0
    deflections: [dy_link4, dz_link4]
gravity: [0.0, 0.0, -9.81]        # m/s^2 in panda_link0's frame (z up)
