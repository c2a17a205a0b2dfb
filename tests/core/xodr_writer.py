"""Synthetic OpenDRIVE files for tests: one straight road along world x with the lane sections a test needs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def straight_road(
    path: Path, length: float, sections: Sequence[tuple[float, str]], road_id: str = '6', offsets: str = ''
) -> Path:
    """Write an .xodr file with one straight road of ``length`` [m] from the origin along +x to ``path``.

    ``sections``: (s [m], the lane section's ``<left>`` / ``<right>`` elements) of each ``laneSection``, in order;
    each gets the centre lane 0. ``offsets``: the ``laneOffset`` elements, before the sections. Returns ``path``.
    """
    lanes = ''.join(
        f'\n      <laneSection s="{s}"><center><lane id="0" type="none"/></center>{sides}</laneSection>'
        for s, sides in sections
    )
    path.write_text(
        f"""<?xml version="1.0"?>
<OpenDRIVE><header revMajor="1" revMinor="6"/>
  <road id="{road_id}" junction="-1" length="{length}">
    <planView><geometry s="0" x="0" y="0" hdg="0" length="{length}"><line/></geometry></planView>
    <lanes>{offsets}{lanes}
    </lanes>
  </road>
</OpenDRIVE>
"""
    )
    return path
