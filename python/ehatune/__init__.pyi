"""Type stubs of ehatune (the extension module ehatune._ehatune)."""

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, "os.PathLike[str]"]
Value = Union[float, int, bool, str]
Progress = Callable[[str, int, int], Any]
Candidates = Union[npt.ArrayLike, Sequence[Sequence[float]], Sequence[Mapping[str, Value]]]
Controller = Union[None, PathLike, Mapping[str, Value]]

class Error(Exception):
    """Anything ehatune refuses or fails at; the message is the command line's."""

class InputError(Error):
    """A bad experiment file, key or value."""

    message: str
    key: Optional[str]
    file: Optional[str]

class UsageError(Error):
    """A bad argument, or a run folder that cannot be used for what was asked."""

class SetupWarning(UserWarning):
    """A run's set-up warning, or why no firmware was written (warnings.warn)."""

class Experiment:
    """An experiment, loaded and checked as the command line loads one."""

    @staticmethod
    def from_toml(
        text: str, base_dir: Optional[PathLike] = None, set: Optional[Mapping[str, Value]] = None
    ) -> "Experiment": ...
    @property
    def name(self) -> str: ...
    @property
    def path(self) -> str: ...
    @property
    def free(self) -> List[Dict[str, Any]]:
        """[search.free] in candidate order: name, low, high, scale, unit, gain."""
    @property
    def controller(self) -> Dict[str, Any]: ...
    def simulate(
        self, controller: Controller = None, scenario: Optional[int] = None, seed: Optional[int] = None
    ) -> Dict[str, Any]:
        """The `simulate --json` document plus "trace": a dict of numpy arrays."""
    def evaluate(
        self,
        candidates: Candidates,
        scenarios: Optional[int] = None,
        seed: Optional[int] = None,
        threads: Optional[int] = None,
    ) -> Dict[str, "np.ndarray"]:
        """Each candidate scored as `simulate --scenarios N --seed S` scores it."""
    def analyze(self, controller: Controller = None) -> Dict[str, Any]:
        """The `analyze --json` document."""

def load(path: PathLike, set: Optional[Mapping[str, Value]] = None) -> Experiment: ...
def tune(
    path: Optional[PathLike] = None,
    out: Optional[PathLike] = None,
    set: Optional[Mapping[str, Value]] = None,
    threads: Optional[int] = None,
    progress: Optional[Progress] = None,
    resume: Optional[PathLike] = None,
    force: bool = False,
) -> str: ...
def sweep(
    path: Optional[PathLike] = None,
    out: Optional[PathLike] = None,
    set: Optional[Mapping[str, Value]] = None,
    threads: Optional[int] = None,
    progress: Optional[Progress] = None,
    resume: Optional[PathLike] = None,
    force: bool = False,
) -> str: ...
def fit(
    path: Optional[PathLike] = None,
    out: Optional[PathLike] = None,
    set: Optional[Mapping[str, Value]] = None,
    threads: Optional[int] = None,
    progress: Optional[Progress] = None,
    resume: Optional[PathLike] = None,
) -> str: ...
def plan(
    path: PathLike,
    set: Optional[Mapping[str, Value]] = None,
    count: int = 3,
    pressure_noise_pa: Optional[float] = 1e4,
    open_loop: bool = True,
    out: Optional[PathLike] = None,
) -> Dict[str, Any]: ...
def verify(
    run: PathLike,
    scenarios: Optional[int] = None,
    seed: Optional[int] = None,
    candidate: Optional[int] = None,
    out: Optional[PathLike] = None,
    threads: Optional[int] = None,
    progress: Optional[Progress] = None,
) -> str: ...

class Run:
    """A run folder read back and checked."""

    def __init__(self, path: PathLike) -> None: ...
    @property
    def path(self) -> str: ...
    @property
    def best(self) -> Dict[str, Any]: ...
    @property
    def manifest(self) -> Dict[str, Any]: ...
    @property
    def experiment(self) -> Experiment: ...
    @property
    def evaluations(self) -> Any:
        """A pandas DataFrame when pandas is installed, else a dict of arrays and lists."""
    def export(
        self,
        format: str = "c",
        candidate: Optional[int] = None,
        out: Optional[PathLike] = None,
        force: bool = False,
        fixed_point: bool = False,
    ) -> str: ...
