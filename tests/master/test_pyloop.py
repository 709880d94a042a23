"""The Python loop's fast path (Execution.do_step): each port and stepper call made with
its arguments converted once (``prepared``: the same buffers, values and communication
point as ``args``), the loop table made from the plan's calls, and the FMI 3 steps, only
they, checked for a request to end the simulation. Bit-identity with the kernel, the
reference for these calls, is test_kernel.py's."""

import ctypes
import dataclasses

import numpy as np
import pytest

from stewartsim.master.execution import Execution
from stewartsim.paths import SYSTEMS

KL = SYSTEMS / "kinematics_loop"
TANK = SYSTEMS / "tank_simulator"


def set_up(system, **kw):
    ex = Execution(system, **kw)
    ex.use_kernel = False
    ex.setup(stop_time=0.01)
    return ex


def test_prepared_arguments_point_at_the_ports_own_buffers_and_keep_the_shared_time(
        require_fmus):
    with set_up(TANK) as ex:
        ex.initialize()
        for call in ex.plan.calls():
            bound = call.stepper if call.kind == "step" else call.port
            assert len(bound.prepared) == len(bound.args)
            for a, p in zip(bound.args, bound.prepared):
                if isinstance(a, ctypes.Array):
                    assert p._obj is a                    # byref: the same buffer
                elif a is ex.plan.time:
                    assert p is a                         # read at each call, not frozen
                elif isinstance(a, ctypes._SimpleCData):
                    assert type(p).__name__ == "CArgObject"
        for st in ex.plan.steppers:
            assert st.prepared[1] is st.time is ex.plan.time


def test_a_prepared_get_and_set_move_the_same_values_as_the_plain_call(require_fmus):
    with set_up(TANK) as ex:
        ex.initialize()
        ex.do_step(5)
        get = next(c.port for c in ex.plan.calls() if c.kind == "get" and c.port.type == "Float64"
                   and len(c.port.names) > 6)
        values = get.array
        assert get.fn(*get.args) == 0
        plain = values.copy()
        values[:] = np.nan
        assert get.fn(*get.prepared) == 0
        np.testing.assert_array_equal(values, plain)
        assert np.all(np.isfinite(plain)) and np.any(plain != 0.0)
        assert values.tolist() == get.slave.get(get.names)
        put = next(c.port for c in ex.plan.calls() if c.kind == "set" and c.port.type == "Float64")
        new = put.array + 1e-3 * np.arange(1, len(put.names) + 1)
        put.array[:] = new                                 # written after binding: seen
        assert put.fn(*put.prepared) == 0
        assert put.slave.get(put.names) == new.tolist()


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_only_fmi3_steps_are_watched_for_a_request_to_stop(fmi_version, require_fmus):
    with set_up(KL, fmi_version=fmi_version) as ex:
        table = ex._loop_table()
        assert len(table) == ex.plan.period
        for row, calls in zip(table, ex.plan.ticks):
            assert [entry[2] for entry in row] == calls
            for fn, args, call, watch in row:
                assert fn is call.fn
                assert args is (call.stepper if call.kind == "step" else call.port).prepared
                assert watch == (call.kind == "step" and fmi_version == 3)
        assert ex._loop_table() is table                  # made once
        ex.plan.ticks = [list(calls) for calls in ex.plan.ticks]
        assert ex._loop_table() is not table              # again for new ticks


def test_a_call_with_its_own_arguments_is_made_with_them(require_fmus):
    with set_up(KL) as ex:
        seen = []
        calls = ex.plan.ticks[0]
        step = next(c for c in calls if c.kind == "step")
        own = tuple(list(step.args))                       # equal, not the stepper's tuple
        assert own is not step.args

        def fn(*args):
            seen.append(args)
            return step.fn(*args)
        ex.plan.ticks = [[dataclasses.replace(c, fn=fn, args=own) if c is step else c
                          for c in tick] for tick in ex.plan.ticks]
        ex.run(0.002)
        assert len(seen) == 1                              # tick 0 of the two
        assert all(a is b for a, b in zip(seen[0], own, strict=True))
