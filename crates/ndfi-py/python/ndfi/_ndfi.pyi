"""Type stubs of ndfi's native module (the docstrings are the module's)."""

from os import PathLike
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Image = npt.NDArray[np.float32]  # (height, width, 4) linear RGBA
# A shading or view option as on the command line, or as Python values:
# 0.5, (0.9, 0.5, 0.2), "blinn-phong", [(30, 40), (200, 10, 0.5)], True.
_Option = Any

SHADING_OPTIONS: list[str]
VIEW_OPTIONS: list[str]
VOLUME_OPTIONS: list[str]
INPUT_OPTIONS: list[str]
# The keywords each call takes as its own: (keyword, default as the CLI writes it, flag).
KEYWORDS: dict[str, list[Tuple[str, Optional[str], bool]]]
__version__: str
# The live view's front end (an ES module; anywidget's `render`), shared
# with `ndfi serve`'s page.
VIEW_JS: str

class Error(Exception):
    """A failure inside ndfi (a corrupt file, say), with ndfi's message."""

class Particles:
    def __init__(
        self,
        positions: npt.ArrayLike,
        radii: Union[float, npt.ArrayLike, None] = None,
        colors: Optional[npt.ArrayLike] = None,
        types: Optional[npt.ArrayLike] = None,
        elements: Optional[Sequence[str]] = None,
        values: Optional[npt.ArrayLike] = None,
    ) -> None: ...
    def __len__(self) -> int: ...
    @property
    def positions(self) -> npt.NDArray[np.float32]: ...
    @property
    def radii(self) -> npt.NDArray[np.float32]: ...
    @property
    def colors(self) -> Optional[npt.NDArray[np.float32]]: ...
    @property
    def types(self) -> Optional[npt.NDArray[np.uint32]]: ...
    @property
    def type_labels(self) -> Optional[list[str]]: ...
    @property
    def bounding_sphere(self) -> Tuple[Tuple[float, float, float], float]: ...
    def colored(
        self,
        by: str,
        colormap: str = "viridis",
        range: Optional[Tuple[float, float]] = None,
    ) -> "Particles": ...
    def write(self, path: _Path) -> None: ...

class Imposter:
    @property
    def path(self) -> str: ...
    @property
    def info(self) -> dict[str, Any]: ...
    def shade(
        self,
        *,
        res: int = 256,
        mip: str = "auto",
        interp: str = "nearest",
        ao: str = "auto",
        **options: _Option,
    ) -> _Image: ...
    def ndf(
        self, view: Tuple[int, int], pixel: Tuple[int, int], level: int = 0
    ) -> npt.NDArray[np.float32]: ...

def read(path: _Path, frame: int = 0, **options: _Option) -> Particles: ...
def render(
    particles: Particles,
    *,
    method: str = "direct",
    res: int = 512,
    height: Optional[int] = None,
    spp: Optional[int] = None,
    bins: int = 8,
    mapping: str = "equal-area",
    no_colors: bool = False,
    ao: str = "off",
    ao_rays: int = 16,
    ao_distance: float = 1e999,  # inf: unbounded
    **options: _Option,
) -> _Image: ...
def bake(
    particles: Particles,
    path: _Path,
    *,
    progress: Optional[Callable[[int, int], Any]] = None,
    res: int = 256,
    views: int = 8,
    bins: int = 8,
    spp: int = 4,
    mapping: str = "equal-area",
    hemisphere: bool = False,
    repr: str = "sparse",
    dtype: str = "f32",
    no_colors: bool = False,
    ao: str = "off",
    ao_rays: int = 16,
    ao_distance: float = 1e999,  # inf: unbounded
) -> Imposter: ...
def open(path: _Path) -> Imposter: ...
def write_image(path: _Path, image: npt.ArrayLike, png16: bool = False) -> None: ...
def read_image(path: _Path) -> _Image: ...

class LiveSession:
    """One live view (the widget's, as a tab's of `ndfi serve`): JSON
    messages change it, `step` gives its frames."""

    def __init__(self, source: Union[_Path, Particles, Imposter], ao: bool = False, **options: _Option) -> None: ...
    def apply(self, message: str) -> None: ...
    def step(self) -> Optional[Tuple[str, bytes]]: ...
    def busy(self) -> bool: ...
    def wait(self) -> Optional[float]: ...
    def hello(self) -> str: ...
    def state(self) -> str: ...
    def command(self, out: Optional[_Path] = None) -> str: ...
    def resting_image(self) -> _Image: ...
