# Elastic links of arms/urdf/two_link_flex.urdf for `modelgen import-urdf` (format: the
# docstring of modelgen/model/urdf.py). Each elastic link runs from its frame's origin to its
# child joint (upper_arm: 0.4 m, forearm: 0.35 m, both along x here); its URDF mass and inertia
# stay a rigid body where the URDF puts them, and its tip carries only a `tip_mass` given here
# (none: 0). Stiffnesses are illustrative (aluminium tubes).
elastic_links:
  upper_arm:
    elastic_length: 0.32          # m, the distal part of the 0.4 m link
    EI: 250.0                     # N m^2, both bending directions
    GJ: 190.0                     # N m^2 (no twist coordinate)
    deflections: [dy_upper, dz_upper]
  forearm:
    elastic_length: 0.30          # m, of 0.35 m
    EI: {y: 90.0, z: 110.0}       # N m^2
    deflections: [dy_fore, dz_fore]
gravity: [0.0, 0.0, -9.81]        # m/s^2 in base_link's frame (z up)
drive_inertia: {joint1: 0.05, joint2: 0.05, joint3: 0.02}   # kg m^2, reflected rotor inertia
