"""The law contract by name (``auvtrack.control.contract``): check_law, a law's own state
apart from the guidance's, laws that allocate, and the generic loop against the loop
specialised on a law (bit for bit)."""
import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
import pytest

from auvtrack import Kernels, Measurement, ReferenceSample, check_law, kernel
from auvtrack.config.scenarios import load_scenario
from auvtrack.control.laws import BUILTIN, ComputedTorque, controller_class
from auvtrack.core import controllers as kc
from auvtrack.engine.batch import simulate_batch
from auvtrack.engine.simulate import Simulation, simulate
from auvtrack.schema import ConfigError


def short(name, t_final=2.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the seed's adaptive gains warn (SPR)
        return load_scenario(name, [f"settings.t_final={t_final}"])


def test_every_builtin_law_passes_check_law():
    for kind in BUILTIN:
        if kind in ("lqr", "heading_lqr"):
            pytest.importorskip("control")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            law = controller_class(kind)()
        assert check_law(law) is law


def test_every_builtin_laws_params_pickle_by_reference():
    """Each built-in law's Params is found again in its own module (a campaign's workers
    receive laws pickled)."""
    import pickle

    for kind in BUILTIN:
        if kind in ("lqr", "heading_lqr"):
            pytest.importorskip("control")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cls = controller_class(kind)
            p = cls().params()
        assert type(p).__module__ == cls.__module__
        assert pickle.loads(pickle.dumps(p)) == p


def test_the_fields_a_law_reads_are_the_loops_in_its_units():
    """A compiled law reads the measurement the loop sees (radians, L, U, T), by name."""
    sim = Simulation(short("seed-ct"))
    meas, ref, _ = sim.snapshot()
    m = Measurement(0.0, *meas)
    r = ReferenceSample(0.0, *ref)
    assert m.psi_rad == pytest.approx(math.radians(30.0)) and m.y_L == 0.0
    assert m.cos_psi == math.cos(m.psi_rad) and m.sin_psi == math.sin(m.psi_rad)
    assert r.y_d_L == 0.0 and r.ydot_d_U == 2.0 and r.psi_d_rad == pytest.approx(1.0)


class _Gain(NamedTuple):
    gain: float


def _law(command, state_rate=None, post_step=None, names=()):
    @dataclass(frozen=True)
    class Law(ComputedTorque):
        Params: ClassVar[type] = _Gain
        kernels: ClassVar[Kernels] = Kernels(command, state_rate, post_step)
        state_names: ClassVar[tuple] = names

        def params(self):
            return _Gain(1.0)

        def initial_state(self, y0, ydot0, psi0, r0):
            return np.zeros(len(names))
    return Law


@kernel
def _nan_command(m, r, p, s):
    return math.nan, 0.0


@kernel
def _zero(m, r, p, s):
    return 0.0, 0.0


@kernel
def _writes_state(m, r, p, s):
    s[0] = 1.0
    return 0.0, 0.0


@kernel
def _half_rate(m, r, p, s, ydd, psidd, ds):
    ds[0] = 1.0  # ds[1] left unwritten


@kernel
def _unknown_field(m, r, p, s):
    return m.heave_L, 0.0


@pytest.mark.parametrize("law, says", [
    (_law(_nan_command), "not two finite angles"),
    (_law(_writes_state, _half_rate, names=("a", "b")), "changed the state"),
    (_law(_zero, _half_rate, names=("a", "b")), "left d/dt of b unwritten"),
    (_law(_unknown_field), "does not compile"),
])
def test_check_law_says_what_is_wrong_in_one_line(law, says):
    with pytest.raises(ConfigError) as e:
        check_law(law())
    assert says in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_a_typing_error_names_the_field_and_the_line():
    with pytest.raises(ConfigError) as e:
        check_law(_law(_unknown_field)())
    assert "heave_L" in str(e.value) and "test_law_contract.py" in str(e.value), str(e.value)


def test_a_positional_law_is_refused_with_a_pointer_to_the_migration():
    @dataclass(frozen=True)
    class Old(ComputedTorque):
        Params: ClassVar = None

    with pytest.raises(ConfigError, match="Params must be a NamedTuple.*migration"):
        check_law(Old)
    bad = type("Bad", (_law(_zero),), {"params": lambda self: np.zeros(1)})
    with pytest.raises(ValueError, match=r"params\(\) must return Bad.Params"):
        check_law(bad())


@kernel
def _ct_with_a_counter_rate(m, r, p, s, ydd, psidd, ds):
    ds[0] = 1.0


def test_a_laws_state_is_its_own_on_a_path():
    """Computed torque with one state of its own whose rate is 1: on a path (the guidance's
    states follow the law's in the loop) it follows the path exactly as the built-in law
    does, and its state is the time."""
    sc = short("path-straight-seed-ct", 3.0)

    @dataclass(frozen=True)
    class Counting(ComputedTorque):
        kernels: ClassVar[Kernels] = Kernels(kc.ct_command, _ct_with_a_counter_rate)
        state_names: ClassVar[tuple] = ("time_T",)

        def initial_state(self, y0, ydot0, psi0, r0):
            return np.zeros(1)

    base = simulate(sc)
    mine = simulate(dataclasses.replace(
        sc, controller=Counting(**{f.name: getattr(sc.controller, f.name)
                                   for f in dataclasses.fields(sc.controller)})))
    np.testing.assert_array_equal(mine.plant_states, base.plant_states)
    t = mine.table()
    np.testing.assert_allclose(t["time_T"], t["t_T"], rtol=0, atol=1e-12)


@kernel
def _ct_allocating(m, r, p, s):
    errors = np.empty(4)  # allocates: runs in the generic loop
    errors[:] = kc.tracking_errors(m, r)
    mu, nu = kc.ct_servo(r, errors[0], errors[1], errors[2], errors[3], p.lam_y, p.lam_psi)
    return kc.invert_model(mu, nu, m, p)


@dataclass(frozen=True)
class _Allocating(ComputedTorque):
    kernels: ClassVar[Kernels] = Kernels(_ct_allocating)


def test_a_law_that_allocates_runs_and_gives_the_same_numbers():
    sc = short("seed-ct")
    mine = dataclasses.replace(sc, controller=_Allocating())
    np.testing.assert_array_equal(simulate(mine).plant_states, simulate(sc).plant_states)


@pytest.mark.slow  # numba types the whole inlined loop before it finds the allocation
def test_a_law_that_allocates_falls_back_from_the_inlined_loop():
    sc = short("seed-ct")
    mine = dataclasses.replace(sc, controller=_Allocating())
    with pytest.warns(RuntimeWarning, match="cannot be inlined"):
        batch = simulate_batch([mine, mine], loop="inlined")
    assert batch.metrics[0] == simulate(mine).metrics


@pytest.mark.slow  # each inlined loop compiles for 20-30 s
@pytest.mark.parametrize("name", [
    "seed-adaptive",  # the law with a state, a projection and the most arithmetic
    "seed-ct", "seed-sliding", "baseline-pid", "path-straight-los"])
def test_the_generic_and_the_inlined_loop_agree_bit_for_bit(name):
    sc = short(name)
    generic = Simulation(sc, loop="generic").run()
    inlined = Simulation(sc, loop="inlined").run()
    np.testing.assert_array_equal(generic.plant_states, inlined.plant_states)
    assert generic.metrics == inlined.metrics


@pytest.mark.slow  # the inlined batch loop compiles for ~20 s
def test_the_inlined_batch_loop_agrees_with_the_generic_single_run():
    sc = short("seed-adaptive")
    batch = simulate_batch([sc, sc], loop="inlined")
    assert batch.metrics[1] == Simulation(sc, loop="generic").run().metrics
