"""Test controllers: the Riccati LQR / LQG of testbed.sim.consistency (controllers.law format).

Stand-ins with the shapes of the paper's designs, so the simulation is tested without the LMI
synthesis (one definition, shared with ``testbed consistency``).
"""

from testbed.sim.consistency import riccati_controller


def state_feedback(plant):
    return riccati_controller(plant, "state_feedback")


def lqg(plant, delayed_fraction: float = 0.0):
    return riccati_controller(plant, "output_feedback", delayed_fraction)
