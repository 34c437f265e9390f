"""Mechanical plants stepped by MuJoCo, with their MPC model taken from MuJoCo's own derivatives.

A `MujocoPlant` loads an MJCF model of hinge and slide joints (nq = nv, no actuator states) and
steps it ``substeps`` MuJoCo timesteps per control period Ts, the input held (zero-order hold).
Its state is x = (qpos - qpos_op, qvel), its input u = ctrl - ctrl_op: deviations from the
operating point (qpos_op, 0, ctrl_op), which must be an equilibrium.

The MPC's model is the linearization at the operating point: MuJoCo's finite-differenced
transition matrices of one timestep (`mujoco.mjd_transitionFD`, centred), A1 and B1, composed
over the period: with the input held, x_{k+1} = A1 x_k + B1 u, so after n substeps
A = A1^n and B = (A1^{n-1} + ... + A1 + I) B1. (At an equilibrium each substep has the same
Jacobians, so this is the derivative of the whole period's step; the tests check it against
finite differences of `step` itself.)

Every step starts from the same MuJoCo state apart from qpos, qvel and ctrl (time 0, zero
warm start), so a step is a function of (x, u) alone; `dynamics_batch` rolls many states out
at once with `mujoco.rollout` (its thread pool with ``threads`` > 1), equal to `dynamics` row
by row, bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from prefmpc_plant.linear import LinearPlant
from prefmpc_plant.nonlinear import NonlinearPlant

__all__ = ["MujocoPlant", "linearize"]

FD_EPS = 1e-6
"""Perturbation of `mujoco.mjd_transitionFD` (centred differences: error ~ FD_EPS^2)."""

_UNITS = {"slide": ("m", "m/s"), "hinge": ("rad", "rad/s")}


def _mujoco() -> Any:
    """The mujoco module, imported when a MuJoCo plant is built (not with prefmpc_plant)."""
    import mujoco

    return mujoco


def linearize(model: Any, data: Any, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of ``substeps`` MuJoCo steps with the control held, at the state and control in
    ``data``, from MuJoCo's centred finite differences of one step (see the module docstring)."""
    mj = _mujoco()
    n = 2 * model.nv + model.na
    A1 = np.zeros((n, n))
    B1 = np.zeros((n, model.nu))
    mj.mjd_transitionFD(model, data, FD_EPS, True, A1, B1, None, None)
    A = np.eye(n)
    S = np.zeros((n, n))  # A1^0 + ... + A1^(k-1)
    for _ in range(int(substeps)):
        S = S + A
        A = A1 @ A
    return A, S @ B1


class MujocoPlant(NonlinearPlant):
    """A MuJoCo model as a plant: ``substeps`` timesteps per period, linearized at the operating
    point.

    Args:
        xml: path of the MJCF file.
        substeps: MuJoCo timesteps per control period (Ts = substeps x the model's timestep).
        outputs: the states that are outputs (y = C x selects them), by name.
        x0_max, x0_min: the box X0 of initial states (x0_min default -x0_max).
        region_min, region_max: the recoverable region (region_min default -region_max), on
            the positions only (+-inf for the rates): a plant that left it rests there.
        name: the plant's name (default: the MJCF model's).
        qpos_op, ctrl_op: the operating point (default zeros); must be an equilibrium.
        u_min, u_max: the input box (default: the actuators' ctrlrange, less ctrl_op).
        input_units: units of the inputs (default: "N" on a slide joint, "N m" on a hinge,
            "" on other transmissions); states are named after their joints ("<joint>" and
            "<joint>_dot"), in m, m/s or rad, rad/s.
        defaults: learning defaults (`prefmpc_plant.model.LEARNING_DEFAULTS`).
        threads: threads of the batched rollout (1: the calling thread).
    """

    def __init__(
        self,
        xml: str | Path,
        *,
        substeps: int,
        outputs: Sequence[str],
        x0_max: Any,
        x0_min: Any = None,
        region_max: Any = np.inf,
        region_min: Any = None,
        name: str | None = None,
        qpos_op: Any = None,
        ctrl_op: Any = None,
        u_min: Any = None,
        u_max: Any = None,
        input_units: Sequence[str] | None = None,
        defaults: Mapping[str, Any] | None = None,
        threads: int = 1,
    ) -> None:
        mj = _mujoco()
        self.xml = Path(xml)
        try:
            self.mj_model = m = mj.MjModel.from_xml_path(str(self.xml))
        except Exception as exc:  # mujoco's own errors: a file it cannot read or parse
            raise ValueError(f"MuJoCo model {self.xml}: {exc}") from exc
        label = name or m.names[: m.names.index(b"\0")].decode() or self.xml.stem
        if m.nq != m.nv or m.na != 0 or m.nu == 0:
            raise ValueError(
                f"plant {label!r}: a MujocoPlant needs hinge and slide joints only (nq = nv), "
                f"no actuator activations and at least one actuator; {self.xml} has nq={m.nq}, "
                f"nv={m.nv}, na={m.na}, nu={m.nu}"
            )
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"plant {label!r}: substeps must be a positive integer: {substeps}")
        self.substeps = int(substeps)
        self.threads = int(threads)
        nq, nu = m.nq, m.nu
        self.qpos_op = np.zeros(nq) if qpos_op is None else np.asarray(qpos_op, dtype=float)
        self.ctrl_op = np.zeros(nu) if ctrl_op is None else np.asarray(ctrl_op, dtype=float)
        if self.qpos_op.shape != (nq,) or self.ctrl_op.shape != (nu,):
            raise ValueError(f"plant {label!r}: qpos_op has {nq} values, ctrl_op {nu}")
        self._data = mj.MjData(m)
        self._datas = [mj.MjData(m) for _ in range(max(self.threads, 1))]
        self._state_spec = mj.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mj.mj_stateSize(m, self._state_spec)
        self._qpos_at = mj.mj_stateSize(m, mj.mjtState.mjSTATE_TIME)
        self._qvel_at = self._qpos_at + nq
        # the MuJoCo state at the operating point: every step starts from it
        self._data.qpos[:] = self.qpos_op
        self._data.ctrl[:] = self.ctrl_op
        mj.mj_forward(m, self._data)
        self._template = np.empty(self._nstate)
        mj.mj_getState(m, self._data, self._template, self._state_spec)
        self._state = self._template.copy()  # `dynamics`' state: the template, x written in
        self._mj = mj
        A, B = linearize(m, self._data, self.substeps)

        joints = [m.joint(j) for j in range(m.njnt)]
        kinds = ["slide" if int(j.type[0]) == int(mj.mjtJoint.mjJNT_SLIDE) else "hinge"
                 for j in joints]  # fmt: skip
        jnames = [j.name or f"q{k + 1}" for k, j in enumerate(joints)]
        state_names = (*jnames, *(f"{n}_dot" for n in jnames))
        state_units = (*(_UNITS[k][0] for k in kinds), *(_UNITS[k][1] for k in kinds))
        missing = [o for o in outputs if o not in state_names]
        if missing or not outputs:
            raise ValueError(f"plant {label!r}: outputs {missing or []} are not among the states "
                             f"{list(state_names)}")  # fmt: skip
        picked = [state_names.index(o) for o in outputs]
        C = np.eye(2 * nq)[picked]
        actuators = [m.actuator(a) for a in range(nu)]
        if input_units is None:
            input_units = [self._actuator_unit(mj, a, kinds) for a in actuators]
        lo = m.actuator_ctrlrange[:, 0] - self.ctrl_op
        hi = m.actuator_ctrlrange[:, 1] - self.ctrl_op
        if not m.actuator_ctrllimited.all() and (u_min is None or u_max is None):
            raise ValueError(f"plant {label!r}: give u_min, u_max or a ctrlrange to every actuator")
        x0_max = np.asarray(x0_max, dtype=float)
        region_max = np.asarray(region_max, dtype=float)
        model = LinearPlant(
            A=A,
            B=B,
            C=C,
            Ts=self.substeps * float(m.opt.timestep),
            u_min=lo if u_min is None else u_min,
            u_max=hi if u_max is None else u_max,
            x_min=np.full(2 * nq, -np.inf),
            x_max=np.full(2 * nq, np.inf),
            x0_min=-x0_max if x0_min is None else x0_min,
            x0_max=x0_max,
            name=label,
            state_names=state_names,
            output_names=tuple(outputs),
            input_names=tuple(a.name or f"u{k + 1}" for k, a in enumerate(actuators)),
            state_units=state_units,
            output_units=tuple(state_units[i] for i in picked),
            input_units=tuple(input_units),
            defaults=defaults or {},
        )
        super().__init__(
            model,
            region_min=-region_max if region_min is None else region_min,
            region_max=region_max,
        )
        if np.isfinite(self.region_min[nq:]).any() or np.isfinite(self.region_max[nq:]).any():
            raise ValueError(
                f"plant {label!r}: its region bounds positions only (a plant that left it is "
                "held at rest there; give +-inf for the rates)"
            )
        rest = self.dynamics(np.zeros(2 * nq), np.zeros(nu))
        if np.max(np.abs(rest)) > 1e-9:
            raise ValueError(
                f"plant {label!r}: the operating point is no equilibrium: one period from it "
                f"ends at {np.array2string(rest, precision=4)}"
            )

    def at_rest(self, x: np.ndarray) -> np.ndarray:
        """Where it left the region, at rest: the positions kept, the velocities zero."""
        x[..., self.mj_model.nq :] = 0.0
        return x

    @staticmethod
    def _actuator_unit(mj: Any, actuator: Any, kinds: list[str]) -> str:
        if int(actuator.trntype[0]) == int(mj.mjtTrn.mjTRN_JOINT):
            return "N" if kinds[int(actuator.trnid[0])] == "slide" else "N m"
        return ""

    def with_period(self, ts: float) -> MujocoPlant:
        """The same plant with the control period ``ts`` (a whole number of timesteps)."""
        dt = float(self.mj_model.opt.timestep)
        n = round(ts / dt)
        if n < 1 or abs(n * dt - ts) > 1e-9 * max(ts, dt):
            raise ValueError(
                f"plant {self.name!r}: ts={ts} s is not a whole number of its {dt} s timesteps"
            )
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._state = self._template.copy()
        new.substeps = n
        A, B = linearize(self.mj_model, self._data, n)
        from dataclasses import replace

        new.model = replace(self.model, A=A, B=B, Ts=n * dt)
        return new

    def _states(self, X: np.ndarray) -> np.ndarray:
        """MuJoCo's full physics states (B, nstate) of the plant states X (B, nx)."""
        nq = self.mj_model.nq
        S = np.tile(self._template, (X.shape[0], 1))
        S[:, self._qpos_at : self._qpos_at + nq] = X[:, :nq] + self.qpos_op
        S[:, self._qvel_at : self._qvel_at + nq] = X[:, nq:]
        return S

    def _plant_states(self, S: np.ndarray) -> np.ndarray:
        nq = self.mj_model.nq
        qpos = S[:, self._qpos_at : self._qpos_at + nq] - self.qpos_op
        return np.concatenate([qpos, S[:, self._qvel_at : self._qvel_at + nq]], axis=1)

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One period of MuJoCo from x with u held: ``substeps`` calls of mj_step, from the
        state `_states` would give (only its qpos and qvel are written)."""
        mj, m, d, state = self._mj, self.mj_model, self._data, self._state
        nq = m.nq
        state[self._qpos_at : self._qpos_at + nq] = x[:nq] + self.qpos_op
        state[self._qvel_at : self._qvel_at + nq] = x[nq:]
        mj.mj_setState(m, d, state, self._state_spec)
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = np.asarray(u, dtype=float) + self.ctrl_op
        mj.mj_step(m, d, nstep=self.substeps)
        return np.concatenate([d.qpos - self.qpos_op, d.qvel])

    def dynamics_batch(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """`dynamics` of every row, in one `mujoco.rollout` call (equal bit for bit)."""
        from mujoco import rollout

        ctrl = np.repeat((U + self.ctrl_op)[:, None, :], self.substeps, axis=1)
        warm = np.zeros((X.shape[0], self.mj_model.nv))
        if self.threads > 1:
            states, _ = rollout.rollout(
                self.mj_model, self._datas, self._states(X), ctrl,
                initial_warmstart=warm, persistent_pool=True,
            )  # fmt: skip
        else:
            states, _ = rollout.rollout(
                self.mj_model, self._datas[0], self._states(X), ctrl, initial_warmstart=warm
            )
        return self._plant_states(states[:, -1])
