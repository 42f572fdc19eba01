"""Numbers printed in Shao et al. (2019): references to compare against, never outputs.

Each entry names its table or section. Units as in the paper's tables unless noted.
"""

#: Table 2: passive RMS, class B road at 40 km/h. Stroke in mm, tyre force in N.
TABLE2 = {
    "IWM-EV": {"body_acc": 0.1806, "susp_defl_mm": 0.9382, "dynamic_tyre_load": 132.5611},
    "DVA-EV": {"body_acc": 0.1570, "susp_defl_mm": 0.8806, "dynamic_tyre_load": 98.6614},
}

#: Section 5.1 / Table 1: the PSO optimum.
PSO_OPTIMUM = {"md": 30.0, "ks": 42288.0, "cs": 1686.0, "kd": 30542.0, "cd": 1157.0}

#: Section 5.1: PSO settings and fitness weights p1..p4.
PSO_SETTINGS = {"w_in": 0.9, "w_fn": 0.1, "c1": 1.3, "c2": 1.7, "iterations": 20}
PSO_WEIGHTS = (0.4, 0.2, 0.2, 0.2)

#: Section 5.2: road of the tests.
ROAD_CLASS, ROAD_SPEED_KMH = "B", 40.0
BUMP = {"height": 0.1, "length": 2.0, "speed_kmh": 25.0}
