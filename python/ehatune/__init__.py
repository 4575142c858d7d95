"""ehatune from Python: tune an electro-hydraulic actuator's position controller.

The same library the ``ehatune`` command line calls, numpy in and out::

    import ehatune
    e = ehatune.load("experiments/default.toml", set={"scenarios.count": 16})
    step = e.simulate()                      # the nominal episode: metrics and a trace
    scores = e.evaluate([[800.0, 2000.0, 1e-5, 500.0, 2e-6]], scenarios=64)
    run = ehatune.tune("experiments/default.toml", threads=2)
    print(ehatune.Run(run).best["objective"])

Numbers are those of the command line, bit for bit: ``Experiment.evaluate`` scores a
candidate exactly as ``ehatune simulate --scenarios N --seed S --json`` scores that
controller, whatever the thread count. Long operations release the interpreter; Ctrl-C stops
them at their next batch and raises ``KeyboardInterrupt``, leaving the run folder to
``resume=``.
"""

from ._ehatune import (  # noqa: F401
    Error,
    Experiment,
    InputError,
    Run,
    SetupWarning,
    UsageError,
    __version__,
    fit,
    load,
    plan,
    sweep,
    tune,
    verify,
)

__all__ = [
    "Error",
    "Experiment",
    "InputError",
    "Run",
    "SetupWarning",
    "UsageError",
    "__version__",
    "fit",
    "load",
    "plan",
    "sweep",
    "tune",
    "verify",
]
