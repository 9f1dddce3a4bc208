# Type stubs of dragd3d.torch (docs/python.md).
from typing import Optional, Sequence, Tuple, Union

import numpy.typing as npt
import torch

from . import Camera, Mesh

TensorLike = Union[torch.Tensor, npt.ArrayLike]

class PoissonSolver:
    F: torch.Tensor
    def __init__(self, V: Union[npt.ArrayLike, torch.Tensor], F: Union[npt.ArrayLike, torch.Tensor],
                 boundary: str = "soft", fixed: Optional[TensorLike] = None) -> None: ...
    @property
    def num_vertices(self) -> int: ...
    @property
    def num_faces(self) -> int: ...
    def solve(self, J: TensorLike) -> torch.Tensor: ...
    def jacobians(self, V: TensorLike) -> torch.Tensor: ...
    def rest_jacobians(self) -> torch.Tensor: ...
    def solve_raw(self, b: torch.Tensor) -> torch.Tensor: ...

def render(V: TensorLike, F: Optional[TensorLike], cameras: Union[Camera, Sequence[Camera]], *,
           uv: Optional[torch.Tensor] = None, fuv: Optional[npt.ArrayLike] = None,
           texture: Optional[torch.Tensor] = None, face_albedo: Optional[torch.Tensor] = None,
           mesh: Optional[Mesh] = None,
           background: Tuple[float, float, float] = (0.0, 0.0, 0.0), light_power: float = 5.0,
           ambient: float = 0.0, antialias: bool = True, srgb: bool = True, smooth_normals: bool = True,
           two_sided_lighting: bool = False) -> torch.Tensor: ...
