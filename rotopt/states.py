"""Indices of the navigation error state, named once.

The 9-state error vector is ``x = (phi_E, phi_N, phi_U, dv_E, dv_N, dv_U, dlat, dlon, dh)``:
attitude errors (rad), velocity errors (m/s, ENU) and position errors (latitude and longitude
in rad, height in m). All errors are computed minus true.
"""

ATT = slice(0, 3)
VEL = slice(3, 6)
POS = slice(6, 9)
N_NAV = 9
VEL_U = 5
HEIGHT = 8
NAMES = ("phi_E", "phi_N", "phi_U", "dv_E", "dv_N", "dv_U", "dlat", "dlon", "dh")
