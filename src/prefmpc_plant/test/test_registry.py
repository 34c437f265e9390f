"""The plant registry: built-ins by name, YAML files, a user's factory by import path, and the
errors that name a bad plant (wrong shapes, NaN, a non-finite model, a step that raises or
returns garbage)."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from prefmpc_plant.model import MODELS_DIR, LinearPlant, make_plant, oscillating_masses
from prefmpc_plant.mujoco_plant import MujocoPlant
from prefmpc_plant.nonlinear import NonlinearPlant, PlantStepError
from prefmpc_plant.registry import PLANTS, PlantError, check_plant, plant_by_name


def test_every_built_in_is_registered_and_loads_checked():
    assert PLANTS.names() == ("oscillating_masses", "double_integrator", "cartpole",
                              "planar_quadrotor")  # fmt: skip
    assert plant_by_name("oscillating_masses") == oscillating_masses()
    di = plant_by_name("double_integrator")
    assert isinstance(di, LinearPlant)
    assert (di.nx, di.nu, di.ny, di.input_names, di.input_units) == (2, 1, 1, ("F",), ("N",))
    for name in ("cartpole", "planar_quadrotor"):
        plant = plant_by_name(name)
        assert isinstance(plant, MujocoPlant)
        assert plant.name == name
        assert plant.defaults["horizon"] == 20
    assert plant_by_name(str(MODELS_DIR / "double_integrator.yaml")) == di


def test_resampling_keeps_to_what_each_plant_can_do():
    assert make_plant("oscillating_masses", 0.1).Ts == 0.1
    assert make_plant("double_integrator", 0.1).Ts == 0.1  # continuous YAML model
    assert make_plant("cartpole", 0.2).substeps == 8
    with pytest.raises(PlantError, match=r"cartpole.*not a whole number"):
        make_plant("cartpole", 0.06)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """A module of the user's, importable as ``myplants``, with good and bad plants."""
    (tmp_path / "myplants.py").write_text(
        textwrap.dedent('''
        import numpy as np
        from prefmpc_plant import LinearPlant, NonlinearPlant

        def model(**changes):
            values = dict(A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.005], [0.1]], C=[[1.0, 0.0]],
                          Ts=0.1, u_min=-1.0, u_max=1.0, x_min=-np.inf, x_max=np.inf,
                          x0_min=-0.5, x0_max=0.5, name="cart", input_names=["F"])
            values.update(changes)
            return LinearPlant(**values)

        class Drag(NonlinearPlant):
            """The double integrator with quadratic drag on the velocity."""
            def __init__(self, raises=False, garbage=None):
                super().__init__(model(), name="drag", region_max=[5.0, 5.0])
                self.raises, self.garbage = raises, garbage
            def dynamics(self, x, u):
                if self.raises and abs(x[0]) > 0.4:
                    raise ZeroDivisionError("the user's bug")
                if self.garbage is not None and abs(x[0]) > 0.4:
                    return self.garbage
                v = x[1] + 0.1 * (u[0] - 0.5 * x[1] * abs(x[1]))
                return np.array([x[0] + 0.1 * v, v])

        def drag():
            return Drag()
        def raising():
            return Drag(raises=True)
        def nan():
            return Drag(garbage=np.array([np.nan, 0.0]))
        def short():
            return Drag(garbage=np.zeros(3))
        def nonfinite_model():
            return model(A=[[np.inf, 0.1], [0.0, 1.0]])
        def wrong_shapes():
            return model(B=[[0.1, 0.2, 0.3]])
        def moving():
            class Moving(Drag):
                def dynamics(self, x, u):
                    return x + 1.0
            return Moving()
        def not_a_plant():
            return object()
        def overrides_step():
            class Own(Drag):
                def step(self, x, u):
                    return x
            return Own()
        def failing_factory():
            raise RuntimeError("no license")
        instance = Drag()
    ''')
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "myplants"
    sys.modules.pop("myplants", None)


def test_a_users_factory_loads_by_import_path(user_module):
    plant = plant_by_name(f"{user_module}:drag")
    assert (plant.name, plant.input_names, plant.output_names) == ("drag", ("F",), ("y1",))
    assert plant_by_name(f"{user_module}:Drag").name == "drag"  # a class is a factory
    assert plant_by_name(f"{user_module}:instance").name == "drag"  # and a plant is itself
    x = np.array([0.3, 0.2])
    np.testing.assert_allclose(plant.step(x, np.array([1.0])), [0.3298, 0.298])


@pytest.mark.parametrize(
    ("factory", "reason"),
    [
        ("raising", r"'drag'.*its step raised ZeroDivisionError\(\"the user's bug\"\) \(at x = "),
        ("nan", r"'drag'.*its step returned non-finite values \[nan"),
        ("short", r"'drag'.*its step returned shape \(3,\), expected \(2,\)"),
        ("nonfinite_model", r"myplants:nonfinite_model.*A must be finite"),
        ("wrong_shapes", r"myplants:wrong_shapes.*B must have shape \(2, nu\)"),
        ("moving", r"myplants:moving.*origin is not at rest"),
        ("not_a_plant", r"myplants:not_a_plant.*got a object; a plant is a"),
        ("overrides_step", r"myplants:overrides_step.*implement dynamics"),
        ("failing_factory", r"myplants:failing_factory.*factory raised RuntimeError"),
        ("missing", r"myplants:missing.*'myplants' has no 'missing'"),
    ],
)
def test_a_bad_plant_is_refused_with_its_name_and_the_reason(user_module, factory, reason):
    with pytest.raises(PlantError, match=reason):
        plant_by_name(f"{user_module}:{factory}")


def test_unknown_names_and_bad_files_are_named(tmp_path):
    with pytest.raises(PlantError, match=r"unknown plant 'pendulum': choose from .*cartpole"):
        plant_by_name("pendulum")
    with pytest.raises(PlantError, match=r"no_module:f.*cannot import 'no_module'"):
        plant_by_name("no_module:f")
    bad = tmp_path / "bad.yaml"
    bad.write_text("A: [[1.0]]\nB: [[1.0]]\nC: [[1.0]]\nu_min: -1\nu_max: 1\nx0_min: -1\n"
                   "x0_max: 1\nu_maxx: 3\n")  # fmt: skip
    with pytest.raises(PlantError, match=r"bad.yaml.*unknown keys \['u_maxx'\]"):
        plant_by_name(str(bad))


def test_a_step_that_fails_during_a_run_is_named_with_the_state(user_module):
    plant = plant_by_name(f"{user_module}:drag")
    plant.garbage = np.array([np.inf, 0.0])  # goes bad after the check
    with pytest.raises(PlantStepError, match=r"'drag'.*non-finite.*at x = \[0.45"):
        plant.step(np.array([0.45, 0.0]), np.zeros(1))
    X = np.array([[0.0, 0.0], [0.45, 0.0]])
    with pytest.raises(PlantStepError, match=r"at x = \[0.45"):
        plant.step_batch(X, np.zeros((2, 1)))


def test_the_contract_attributes_come_from_the_model():
    model = oscillating_masses()

    class Linear(NonlinearPlant):
        def dynamics(self, x, u):
            return model.step(x, u)

    plant = check_plant(Linear(model, name="copy"), "copy")
    for name in ("A", "B", "C", "Ts", "u_min", "x0_max", "state_names", "input_units"):
        assert np.array_equal(getattr(plant, name), getattr(model, name))
    assert (plant.nx, plant.nu, plant.ny, plant.name) == (6, 2, 3, "copy")
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(plant.sample_x0(rng, 3),
                                  model.sample_x0(np.random.default_rng(0), 3))  # fmt: skip
    assert plant.recoverable(np.full((4, 6), 1e9)).all()  # no region: recoverable everywhere
    with pytest.raises(AttributeError, match="no attribute 'Q'"):
        _ = plant.Q
