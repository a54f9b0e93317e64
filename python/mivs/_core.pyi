"""Type stubs of the C++ extension as ``mivs._core`` re-exports it (hand-written;
tests/python/test_stubs.py keeps the names equal to the module's)."""

from types import ModuleType
from typing import overload

import numpy as np
import numpy.typing as npt

_Array = npt.NDArray[np.float64]

PATHS: tuple[str, ...]
BUILT: tuple[str, ...]
SUPPORTED: tuple[str, ...]
PATH: str
kernel_path: str
MIN_BINS: int
MAX_BINS: int
MIN_DEPTH: float
MAX_DEPTH: float

def load(path: str | None = None) -> ModuleType: ...
def cpu_paths() -> list[str]: ...

class MIDerivatives:
    @property
    def value(self) -> float: ...
    @property
    def gradient(self) -> _Array: ...
    @property
    def hessian(self) -> _Array: ...

class MIKernel:
    def __init__(
        self,
        reference: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        *,
        px: float,
        py: float,
        u0: float,
        v0: float,
        depth: float,
        bins: int = 8,
        border: int = 1,
        depth_map: npt.ArrayLike | None = None,
    ) -> None: ...
    def value(self, image: npt.ArrayLike) -> float: ...
    def derivatives(self, image: npt.ArrayLike, *, kind: str = "none") -> MIDerivatives: ...
    def histogram(self, image: npt.ArrayLike) -> tuple[_Array, _Array, _Array]: ...
    def entropies(self, image: npt.ArrayLike) -> tuple[float, float, float]: ...
    @property
    def pixel_count(self) -> int: ...
    @property
    def bins(self) -> int: ...
    @property
    def depth(self) -> float: ...

class PhotometricKernel:
    def __init__(
        self,
        reference: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        *,
        px: float,
        py: float,
        u0: float,
        v0: float,
        depth: float,
        border: int = 1,
    ) -> None: ...
    def cost(self, image: npt.ArrayLike) -> float: ...
    def terms(
        self, image: npt.ArrayLike, interaction_image: npt.ArrayLike | None = None, *, with_normal: bool = False
    ) -> tuple[float, _Array, _Array]: ...

@overload
def bspline3(t: float) -> float: ...
@overload
def bspline3(t: npt.ArrayLike) -> _Array: ...
@overload
def bspline3_d1(t: float) -> float: ...
@overload
def bspline3_d1(t: npt.ArrayLike) -> _Array: ...
@overload
def bspline3_d2(t: float) -> float: ...
@overload
def bspline3_d2(t: npt.ArrayLike) -> _Array: ...
def check_intensities(image: npt.ArrayLike, name: str) -> None: ...
def mi_derivatives(
    image: npt.ArrayLike,
    reference: npt.ArrayLike,
    J_I_v: npt.ArrayLike,
    d2I_dv2: npt.ArrayLike | None = None,
    *,
    bins: int = 8,
    kind: str = "full",
) -> MIDerivatives: ...
def mutual_information_256(image: npt.ArrayLike, reference: npt.ArrayLike) -> float: ...
def point_interaction(x: float, y: float, depth: float) -> _Array: ...
def warp_hessian(x: float, y: float, depth: float) -> tuple[_Array, _Array]: ...
def warped_mutual_information(
    image: npt.ArrayLike, reference: npt.ArrayLike, homographies: npt.ArrayLike, *, bins: int = 8
) -> tuple[_Array, _Array, _Array, _Array]: ...
