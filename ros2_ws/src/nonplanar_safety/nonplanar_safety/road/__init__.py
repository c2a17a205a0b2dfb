"""Road surfaces: the surface geometry core, OpenDRIVE-like roads, localization and patches.

Sign conventions: ``docs/conventions.md``, the one place they are documented (summary in
:mod:`nonplanar_safety.road.road`).
"""

from .builtin import BUILTIN_ROADS, builtin_road_defaults, parse_road_params
from .errors import OffRoadError, RoadError
from .loading import is_xodr, load_road, road_from_args
from .localize import Localizer, SurfacePose
from .patch import (
    DEFAULT_PATCH_DS,
    DEFAULT_PATCH_DY,
    DEFAULT_PATCH_HALF_WIDTH,
    DEFAULT_PATCH_LENGTH,
    PatchSamples,
    PatchSurface,
    sample_patch,
)
from .road import Road
from .surface import GRAVITY, PlaneSurface, Surface, SurfaceGeometry, SurfacePartials, geometry, rotation_2d

__all__ = [
    'BUILTIN_ROADS',
    'DEFAULT_PATCH_DS',
    'DEFAULT_PATCH_DY',
    'DEFAULT_PATCH_HALF_WIDTH',
    'DEFAULT_PATCH_LENGTH',
    'GRAVITY',
    'Localizer',
    'OffRoadError',
    'PatchSamples',
    'PatchSurface',
    'PlaneSurface',
    'Road',
    'RoadError',
    'Surface',
    'SurfaceGeometry',
    'SurfacePartials',
    'SurfacePose',
    'builtin_road_defaults',
    'geometry',
    'is_xodr',
    'load_road',
    'parse_road_params',
    'road_from_args',
    'rotation_2d',
    'sample_patch',
]
