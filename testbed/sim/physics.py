"""The MuJoCo plant: the MJCF quarter car on a heightfield road, stepped by the loop.

(being filled in: PhysicsOptions is the public option record)
"""

from __future__ import annotations

import dataclasses

TYRE_MODELS = ("force", "contact")


@dataclasses.dataclass(frozen=True)
class PhysicsOptions:
    """Options of the physics model (SI).

    tyre: ``"force"`` (default): ``kt * max(0, h_road(x) - z_tyre)`` from the hfield's own
        surface, computed in-engine at every RK4 stage; ``"contact"``: a light contact-patch
        body on a kt spring in stiff engine contact with the hfield (DESIGN.md 4b).
    dt: physics step, s (1e-3 default; the contact tyre needs <= 2e-4).
    integrator: MuJoCo integrator name (``"RK4"`` default).
    hfield_spacing: heightfield grid spacing along the road, m (0.01 default).
    bump_stops: hard suspension travel stops at +-zmax from equilibrium (off by default).
    tyre_radius: rigid-wheel envelope radius, m (None: point contact, the paper's model).
    contact_patch_mass: mass of the contact-patch body (contact tyre only), kg, taken from mu.
    """

    tyre: str = "force"
    dt: float = 1e-3
    integrator: str = "RK4"
    hfield_spacing: float = 0.01
    bump_stops: bool = False
    tyre_radius: float | None = None
    contact_patch_mass: float = 1.0
