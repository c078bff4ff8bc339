# Type hints for the bayesid package (framework/python/bayesid/__init__.py).
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import numpy.typing as npt

__version__: str
plugin_api_version: int

ArrayLike = npt.ArrayLike
Result = dict[str, Any]

class Error(Exception):
    exit_code: int

class SpecError(Error):
    spec: str
    position: int
    length: int
    message: str

class DataError(Error):
    file: str
    row: int
    column: int
    message: str

class PluginError(Error):
    file: str

class NumericalError(Error):
    context: str

class UsageError(Error): ...

class OutputError(Error):
    file: str

class Pipeline:
    def __init__(self, spec: str, inputs: Sequence[str] | None = ..., outputs: Sequence[str] | None = ...) -> None: ...
    @property
    def canonical(self) -> str: ...
    def explain(self) -> str: ...
    def run(self, u: ArrayLike, y: ArrayLike, *, truth: ArrayLike | None = ..., seed: int = ...,
            detrend: bool = ..., split: float | None = ..., validation: tuple[ArrayLike, ArrayLike] | None = ...,
            source: str = ...) -> Result: ...
    def stream(self, *, truth: ArrayLike | None = ..., seed: int = ...) -> Stream: ...

def fit(spec: str, u: ArrayLike, y: ArrayLike, *, truth: ArrayLike | None = ..., seed: int = ...,
        detrend: bool = ..., split: float | None = ..., validation: tuple[ArrayLike, ArrayLike] | None = ...,
        inputs: Sequence[str] | None = ..., outputs: Sequence[str] | None = ...) -> Result: ...

class Stream:
    def __init__(self, pipeline: Pipeline | str, *, truth: ArrayLike | None = ..., seed: int = ...) -> None: ...
    def push(self, u: ArrayLike, y: ArrayLike) -> list[dict[str, Any]]: ...
    def finish(self) -> Result: ...
    @property
    def samples(self) -> int: ...

class online:
    result: Result | None
    def __init__(self, spec: str | Pipeline, u: ArrayLike, y: ArrayLike, *, chunk: int = ...,
                 truth: ArrayLike | None = ..., seed: int = ...) -> None: ...
    def __iter__(self) -> Iterator[dict[str, Any]]: ...

def simulate(spec: str) -> list[dict[str, Any]]: ...
def plugins(kind: str | None = ...) -> list[dict[str, Any]]: ...
def plugin_report() -> dict[str, Any]: ...
def study(data: str | Sequence[str], estimators: Mapping[str, str] | Sequence[tuple[str, str]], out: str, *,
          metrics: Sequence[str] = ..., jobs: int = ..., seed: int = ..., split: float = ...,
          detrend: bool = ..., plot: str = ..., workers: str = ...) -> dict[str, Any]: ...
