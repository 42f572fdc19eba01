"""The MuJoCo model of the quarter car: MJCF template filled from the vehicle definition.

Tyre models and their measured limits live here (no MuJoCo import), so scenario validation and
the CLI can state them without loading the engine.
"""

#: tyre models of the physics plant (testbed.sim.physics.PhysicsOptions.tyre).
TYRE_MODELS = ("force", "contact")
#: largest physics step per tyre model, s (force tyre: bump nRMS with cor1 1.1e-5 at 1e-3, 9e-5 at
#: 2e-3, RK4 on the 12 Hz wheel hop and the road's first-order hold; contact tyre: bump nRMS with cor1 is 0.8 % at 1e-4, 5.5 % at 2e-4).
MAX_DT = {"force": 2e-3, "contact": 1e-4}
#: largest omega * dt per tyre model, omega the fastest mode (rad/s): the measured MAX_DT above on
#: the shipped car (wheel hop 74.4 rad/s; contact patch sqrt(kt / 0.25 kg) = 1000 rad/s), so a
#: stiffer or lighter user car gets a proportionally smaller step limit.
MAX_OMEGA_DT = {"force": 0.149, "contact": 0.1}
#: largest hfield spacing per tyre model, m (the surface is linear between samples; measured bump
#: nRMS against the 1 cm profile: 0.039 % at 2 cm, 0.29 % at 5 cm, 1.2 % at 10 cm).
MAX_SPACING = {"force": 0.02, "contact": 0.02}
#: default physics step per tyre model, s (the contact tyre chatters at 1 ms).
DEFAULT_DT = {"force": 1e-3, "contact": 1e-4}
