"""A node's /diagnostics: the name and hardware_id of its statuses, and their publisher.

Each status a node reports is named by its component (``'planner'``); :func:`publish_diagnostics` publishes it as
``'<fully qualified node name>: <component>'`` with the node's hardware_id (the ``hardware_id`` parameter, or
``'<hostname>:<namespace>'``).
"""

from __future__ import annotations

import socket
from collections.abc import Sequence
from dataclasses import replace

from nonplanar_msgs_py import DiagnosticEntry, DiagnosticReport

from .endpoints import contract_publisher
from .parameters import HARDWARE_ID_PARAM

__all__ = ['status_name', 'hardware_id', 'publish_diagnostics', 'diagnostics_publisher']


def status_name(node, component: str) -> str:
    """Name of the /diagnostics status ``component`` of ``node``: ``'<fully qualified node name>: <component>'``,
    e.g. ``'/ego/safety_node: planner'`` (what ``diagnostic_updater`` does: each instance of a node has its own)."""
    return f'{node.get_fully_qualified_name()}: {component}'


def hardware_id(node) -> str:
    """The ``hardware_id`` of ``node``'s statuses: its ``hardware_id`` parameter, or ``'<hostname>:<namespace>'``
    when that is '' or not declared."""
    value = node.get_parameter(HARDWARE_ID_PARAM.name).value if node.has_parameter(HARDWARE_ID_PARAM.name) else ''
    return value or f'{socket.gethostname()}:{node.get_namespace()}'


def publish_diagnostics(node, publisher, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None:
    """Publish one /diagnostics array of ``node``. Each entry is named by its component (``'planner'``): it is
    published as :func:`status_name` (``'/ego/safety_node: planner'``) with :func:`hardware_id` (unless the entry
    has a hardware_id of its own)."""
    hw = hardware_id(node)
    statuses = tuple(replace(e, name=status_name(node, e.name), hardware_id=e.hardware_id or hw) for e in entries)
    publisher.publish(DiagnosticReport(stamp_ns=stamp_ns, statuses=statuses).to_msg())


def diagnostics_publisher(node):
    """Publisher for the contract topic ``diagnostics`` (/diagnostics)."""
    return contract_publisher(node, 'diagnostics')
