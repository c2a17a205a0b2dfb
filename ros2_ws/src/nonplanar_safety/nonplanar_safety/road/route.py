"""A route through an OpenDRIVE map: the roads a vehicle drives, in order, each with its direction and lane.

:class:`RouteStep` is what the map's lane graph (routing) hands to the importer (one road surface along the
route): the importer follows the lane inside each road by the lane links between lane sections, and takes the
lane at each road's entry from the step, since across a junction the lane id changes
(``junction/connection/laneLink``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ['RouteStep']


@dataclass(frozen=True)
class RouteStep:
    """One road of a route.

    Attributes:
        road_id: the ``road@id`` in the map.
        reverse: the route drives the road against its s direction (from s = length to s = 0).
        lane_id: the followed lane's id where the route enters the road: in its first lane section when
            ``reverse`` is false, in its last when true (OpenDRIVE lane ids: negative right of the reference
            line, positive left, 0 the centre lane, which is never followed).
    """

    road_id: str
    reverse: bool
    lane_id: int

    def __post_init__(self):
        if not isinstance(self.road_id, str) or not self.road_id:
            raise ValueError(f'RouteStep.road_id: expected a non-empty string, got {self.road_id!r}')
        if not isinstance(self.reverse, bool):
            raise ValueError(f'RouteStep.reverse: expected a bool, got {self.reverse!r}')
        if isinstance(self.lane_id, bool) or not isinstance(self.lane_id, int) or self.lane_id == 0:
            raise ValueError(f'RouteStep.lane_id: expected a nonzero integer lane id, got {self.lane_id!r}')

    def __str__(self) -> str:
        return f'{self.road_id}{"(rev)" if self.reverse else ""}:{self.lane_id}'
