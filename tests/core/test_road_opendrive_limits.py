"""OpenDRIVE files are read bounded and their values checked against the road limits (nonplanar_safety.road.bounds):
a RoadError naming the file and the element, never a MemoryError, a hang or an accepted absurd road.

Each case here was accepted, or blocked, before these limits existed (the lengths are kept small enough that the old
code accepted them instead of running out of memory).
"""

from __future__ import annotations

import os
import re
import threading

import pytest

from nonplanar_safety.road import RoadError, load_road
from nonplanar_safety.road.bounds import MAX_XODR_BYTES
from nonplanar_safety.road.opendrive import MAX_LANES_PER_SECTION

#: Watchdog for the case that blocked before (opening a FIFO without a writer); the refusal itself is at once.
BLOCK_TIMEOUT = 10.0

RIGHT_LANE = '<lane id="-1" type="driving"><width sOffset="0" a="3.5"/></lane>'


def _xodr(length='20', elevation='', sections='', right=RIGHT_LANE):
    return f"""<?xml version="1.0"?>
<OpenDRIVE>
  <header revMajor="1" revMinor="6"/>
  <road id="1" junction="-1" length="{length}">
    <planView><geometry s="0" x="0" y="0" hdg="0" length="{length}"><line/></geometry></planView>
    <elevationProfile>{elevation}</elevationProfile>
    <lanes>
      <laneSection s="0"><center><lane id="0" type="none"/></center><right>{right}</right></laneSection>
      {sections}
    </lanes>
  </road>
</OpenDRIVE>
"""


CASES = [
    ('length_200km', {'length': '2e5'}, r'road 1 / planView: the route reaches 200000 m, longer than the limit'),
    (
        'lane_section_beyond_road',
        {
            'sections': f'<laneSection s="1e6"><center><lane id="0" type="none"/></center><right>{RIGHT_LANE}</right>'
            '</laneSection>'
        },
        r'road 1 / lanes / laneSection\[1\]\.s: 1e\+06 is beyond the end of the road \(20 m\)',
    ),
    (
        'elevation_coefficient',
        {'elevation': '<elevation s="0" a="0" b="1e300" c="0" d="0"/>'},
        r'elevationProfile\[0\]: elevation \|z\| \[m\] reaches',
    ),
    ('grade', {'elevation': '<elevation s="0" a="0" b="3" c="0" d="0"/>'}, r'grade \|dz/ds\| reaches 3,'),
    (
        'lane_width',
        {'right': '<lane id="-1" type="driving"><width sOffset="0" a="30"/></lane>'},
        r'lane_width_profile: lane width 30 m at s = 0\.000 is wider than 20\.0 m',
    ),
    (
        'lane_reach',  # an inner lane of 1e300 m puts the followed (default: the driving) lane beyond the limit
        {
            'right': '<lane id="-1" type="border"><width sOffset="0" a="1e300"/></lane>'
            '<lane id="-2" type="driving"><width sOffset="0" a="3.5"/></lane>'
        },
        r'lanes: the followed lane reaches \|y\| = 1e\+300 m, beyond the half-width limit of 100',
    ),
    (
        'too_many_lanes',
        {
            'right': ''.join(
                f'<lane id="-{i}" type="driving"><width sOffset="0" a="0.1"/></lane>'
                for i in range(1, MAX_LANES_PER_SECTION + 1)
            )
        },
        rf'laneSection\[0\]: {MAX_LANES_PER_SECTION + 1} lanes, more than the limit of {MAX_LANES_PER_SECTION}',
    ),
]


@pytest.mark.parametrize(('label', 'kw', 'message'), CASES, ids=[c[0] for c in CASES])
def test_values_beyond_the_limits_are_named(tmp_path, label, kw, message):
    path = tmp_path / f'{label}.xodr'
    path.write_text(_xodr(**kw))
    with pytest.raises(RoadError, match=message) as info:
        load_road(path)
    assert str(info.value).startswith(str(path)), 'the message names the file'


def _fifo(tmp_path):
    p = tmp_path / 'fifo.xodr'
    os.mkfifo(p)
    return p


def _large(tmp_path):
    p = tmp_path / 'large.xodr'
    # well-formed XML of one byte more than the limit (blank space inside the root): a reader without the limit
    # reads and parses all of it
    head, tail = b'<OpenDRIVE>', b'</OpenDRIVE>'
    p.write_bytes(head + b' ' * (MAX_XODR_BYTES + 1 - len(head) - len(tail)) + tail)
    return p


def _device(tmp_path):
    p = tmp_path / 'device.xodr'
    p.symlink_to('/dev/null')
    return p


PATHS = [
    ('fifo', _fifo, r'fifo\.xodr: cannot read OpenDRIVE file \(not a regular file'),  # blocked in open() before
    ('device', _device, r'device\.xodr: cannot read OpenDRIVE file \(not a regular file'),
    ('too_large', _large, rf'large\.xodr: OpenDRIVE file of {MAX_XODR_BYTES + 1} bytes is larger than the limit'),
    ('name_too_long', lambda tmp_path: 'x' * 300 + '.xodr', r'\(305 characters\): cannot read OpenDRIVE file'),
]


@pytest.mark.parametrize(('label', 'make', 'message'), PATHS, ids=[p[0] for p in PATHS])
def test_paths_that_cannot_be_read_are_named(tmp_path, label, make, message):
    out = {}

    def run():
        try:
            load_road(make(tmp_path))
        except BaseException as exc:  # reported to the test
            out['exc'] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(BLOCK_TIMEOUT)
    assert not t.is_alive(), f'{label}: load_road blocked for {BLOCK_TIMEOUT} s'
    assert isinstance(out.get('exc'), RoadError), repr(out.get('exc'))
    assert re.search(message, str(out['exc'])), str(out['exc'])


def test_the_limits_keep_a_valid_file_valid(tmp_path):
    """The same template within the limits imports (the cases above fail for their one value only)."""
    path = tmp_path / 'ok.xodr'
    path.write_text(_xodr(elevation='<elevation s="0" a="100" b="0.3" c="0" d="0"/>'))
    road = load_road(path)
    assert road.s_max == pytest.approx(20.0) and float(road.elevation(20.0)) == pytest.approx(106.0, abs=1e-12)
