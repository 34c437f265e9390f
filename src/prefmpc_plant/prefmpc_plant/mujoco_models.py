"""The MuJoCo plants that ship with prefmpc: a cart-pole balanced upright, a planar quadrotor.

Each factory is the plant's whole definition beside its MJCF file in ``models/``: the period,
the outputs, X0, the recoverable region and the learning defaults that suit it (why each, in
docs/plants.md). The registry (`prefmpc_plant.registry`) names them.
"""

from __future__ import annotations

import numpy as np

from prefmpc_plant.linear import MODELS_DIR
from prefmpc_plant.mujoco_plant import MujocoPlant

__all__ = ["cartpole", "planar_quadrotor"]

INF = np.inf


def cartpole(threads: int = 1) -> MujocoPlant:
    """The cart-pole balanced upright: x = (cart [m], pole [rad], their rates), u = the force
    on the cart, |F| <= 10 N; y = (cart, pole). Ts = 0.1 s (four 25 ms timesteps): the pole
    falls with a time constant of 0.19 s (its linearization's unstable pole, 5.2 /s), and a
    10 Hz MPC holds it; at 0.05 s most C^0 controllers were too slow to settle in the steps
    an episode can afford (docs/plants.md). X0: cart within 0.5 m of the centre, pole within
    0.2 rad of upright, rates within 0.2. Recoverable: the cart within 2 m (the track) and the
    pole within 0.8 rad of upright; beyond, the plant rests where it left."""
    return MujocoPlant(
        MODELS_DIR / "cartpole.xml",
        substeps=4,
        outputs=("cart", "pole"),
        x0_max=[0.5, 0.2, 0.2, 0.2],
        region_max=[2.0, 0.8, INF, INF],
        defaults={"horizon": 20, "n_steps": 40, "eps": 0.05, "c0_log10_range": (-2.0, 2.0)},
        threads=threads,
    )


def planar_quadrotor(threads: int = 1) -> MujocoPlant:
    """The planar quadrotor hovering: x = (x [m], z [m], pitch [rad], their rates), u = each
    rotor's thrust beyond hover, |u| <= 2 N (hover is 2.45 N each); y = (x, z). Ts = 0.05 s
    (two 25 ms timesteps). X0: within 0.5 m of the hover point, pitch within 0.2 rad, rates
    within 0.2. Recoverable: within 3 m, pitch within 1 rad (tilted further, the rotors cannot
    hold the altitude: cos(pitch) x their largest thrust, 8.9 N, is below its weight, 4.9 N,
    from 0.99 rad on)."""
    return MujocoPlant(
        MODELS_DIR / "planar_quadrotor.xml",
        substeps=2,
        outputs=("x", "z"),
        x0_max=[0.5, 0.5, 0.2, 0.2, 0.2, 0.2],
        region_max=[3.0, 3.0, 1.0, INF, INF, INF],
        input_units=("N", "N"),
        defaults={"horizon": 20, "n_steps": 60, "eps": 0.05, "c0_log10_range": (-2.0, 2.0)},
        threads=threads,
    )
