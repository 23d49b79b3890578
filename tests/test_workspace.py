"""Model apart from run data: each run's workspace has its own buffers on one loaded library."""

import numpy as np

import bipedsim
from bipedsim.compiled_phase import CompiledPhase


def test_two_runs_on_one_model_interleaved_give_the_separate_results():
    """Two workspaces of one Model, their controlled phases stepped alternately with different
    controller vectors, give exactly what each gives alone."""
    model = bipedsim.load_model("olensek8")
    name = next(iter(model.phases))
    first, second = (CompiledPhase(model, name, model.workspace()) for _ in range(2))
    alone = CompiledPhase(model, name, model.workspace())
    step = first._step
    rng = np.random.default_rng(5)
    args = [rng.normal(0, 0.1, a.size) for a in step.inputs]
    other = [a + rng.normal(0, 0.1, a.size) for a in args]
    for buf, a in zip(first._step.inputs, args):
        buf[:] = a
    for buf, a in zip(second._step.inputs, other):
        buf[:] = a
    interleaved = []
    for _ in range(3):
        out = first._step.call()
        second._step.call()  # between the call and the read: shared output buffers would show here
        interleaved.append([o.copy() for o in out])
    separate = [o.copy() for o in alone._step(*args)]
    for got in interleaved:
        for a, b in zip(got, separate):
            np.testing.assert_array_equal(a, b)
    assert first._step.inputs[0] is not second._step.inputs[0]
    assert first._step.outputs[0] is not second._step.outputs[0]
