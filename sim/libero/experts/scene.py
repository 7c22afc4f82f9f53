"""What the LIBERO experts know about LIBERO-Goal's kitchen: grip points and goal offsets.

Measured in LIBERO-Goal's scene (libero 0.1.1); the hand-written experts (`sim.libero.experts`)
and the goal-driven one (`sim.libero.experts.goal`) share them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sim.libero.env import LiberoEnv

BOWL = "akita_black_bowl_1"
PLATE = "plate_1"
CHEESE = "cream_cheese_1"
BOTTLE = "wine_bottle_1"

# Grip sites relative to each object's origin (its bottom centre; the cream cheese's centre).
# The bowl is held by its rim wall, the fingers across it along world y; the bottle by its neck.
BOWL_GRASP = (0.0, 0.048, 0.038)
CHEESE_GRASP = (0.0, 0.0, 0.003)
BOTTLE_GRASP = (0.0, 0.0, 0.125)
# The plate by its rim wall on the robot's left (+y), like the bowl: on its right the hand
# would hit the cabinet.
PLATE_GRASP = (0.0, 0.06, 0.012)
# The plate's goal inside the stove-front region (m from its centre, within its 4 cm half size):
# toward the stove's far side, so that the plate clears the cream cheese in front of it.
STOVE_FRONT = (0.0, 0.025, 0.0)

# The bottle on the rack. The site `wine_rack_1_top_region` sits at the lip of the rack's upper
# shelf, which slopes 28 deg up toward -y; libero's `On` wants the bottle's origin (its bottom
# centre) within 2.2 cm of the shelf plane, 0-10 cm upslope of the lip, touching the rack.
# Stood upright there, the bottle topples once the fingers leave it (0 of 10 fixed states
# stayed, measured), so it is laid down along the slope, neck upslope: the hand turns it 62 deg
# about world x once lifted. Its origin goes 3.5 cm upslope of the lip and 2 cm off the shelf
# plane (m, in the site's frame: upslope, normal, and x), 5 cm toward the robot from the rack's
# centre post, which a bottle on the centre line hits.
RACK_UPSLOPE = 0.035
RACK_NORMAL = 0.02
RACK_X = -0.05
RACK_TILT = 62.0  # deg about world x
RACK_RELEASE_STEPS = 15  # the fingers open wide before backing out along the neck

# The bowl starts in front of the top drawer: once the drawer is open, its front stands 1-2 cm
# from where the hand's far end (10 cm along the finger axis) must be to grip the rim, and no
# yaw of a rim grip clears it. So the bowl is first set aside, 7 cm further left (+y), where the
# hand's far end stays 2 cm clear of the open drawer, and 5 cm toward the robot, clear of the
# cream cheese (m from the bowl's start-region site). Nearer the robot than that, the arm
# cannot bring the hand down to the rim's grip height (measured at 11 cm toward it).
BOWL_ASIDE = (-0.05, 0.07, 0.003)
# The bowl's goal in the open top drawer, from the drawer's region site (which moves with the
# drawer): the floor is 2.7 cm under the site, and 1 cm out from the site's centre (+y) keeps
# the bowl (11 cm across) clear of the cabinet's front edge above the drawer's back half.
IN_TOP_DRAWER = (0.0, 0.01, -0.027)

PLATE_TOP = 0.016  # m, plate surface above the plate's origin
BURNER_TOP = 0.025  # m, burner surface above the cook-region site
CABINET_TOP = 0.001  # m, cabinet top above its top_side site


def on_rack(env: LiberoEnv) -> np.ndarray:
    """The bottle origin's goal on the rack (world, m): the site's rows are libero's own frame
    for the `On` check (upslope = row 2, shelf normal = row 1)."""
    site = "wine_rack_1_top_region"
    rows = np.asarray(env.raw.sim.data.get_site_xmat(site))
    return env.site_pos(site) + RACK_UPSLOPE * rows[2] + RACK_NORMAL * rows[1] + [RACK_X, 0, 0]
