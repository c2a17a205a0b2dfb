"""Topic endpoints of the nodes: publishers and subscriptions of the contract topics, with lean middleware events.

:func:`contract_publisher` and :func:`contract_subscription` create the endpoint of a contract topic
(``TOPICS[key]``: type, relative name, named QoS); :class:`LeanEventsMixin` gives every endpoint of a node only the
middleware event handler that can matter; :class:`SampledInputs` is the callback group of latest-value inputs
read by a timer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import QoSProfile

from nonplanar_msgs_py import TOPICS

__all__ = ['LeanEventsMixin', 'contract_publisher', 'contract_subscription', 'SampledInputs']


# ----------------------------------------------------------------------------- middleware events
#
# rclpy's defaults give every publisher and subscription two event handlers (incompatible QoS, incompatible
# type) that the executor adds to its wait set and polls on every wake-up. With the node's own topics plus
# rclpy's /clock subscription and /parameter_events publisher that is 15-25 handlers per node, about a fifth
# of a node's per-message cost (microbenchmark, 5 subscriptions + 3 publishers: 136 -> 113 us of CPU per
# message; the whole graph in bench/bench_graph.py: about -4 % CPU, real-time factor within the noise). The
# contract fixes the types, so only the diagnostic that can really occur between our nodes and a third
# party's is kept: a subscription whose QoS is incompatible with a publisher logs a warning (the input then
# also shows as stale on /diagnostics, as any missing input does).


def _publisher_events() -> PublisherEventCallbacks:
    return PublisherEventCallbacks(use_default_callbacks=False)


def _subscription_events(node, topic: str) -> SubscriptionEventCallbacks:
    def incompatible_qos(event) -> None:
        policy = getattr(event.last_policy_kind, 'name', str(event.last_policy_kind)).replace('RMW_QOS_POLICY_', '')
        node.get_logger().warn(
            f"incompatible QoS on '{topic}' (policy {policy}, {event.total_count} publisher(s) so far): "
            'no messages will be received from it'
        )

    return SubscriptionEventCallbacks(incompatible_qos=incompatible_qos, use_default_callbacks=False)


class LeanEventsMixin:
    """Node mixin (first base): the event handlers above for every publisher (lifecycle ones too) and
    subscription it creates, rclpy's own included (the /clock subscription of the time source,
    /parameter_events), unless the caller passes ``event_callbacks``. ``class SimNode(LeanEventsMixin, Node)``."""

    def create_publisher(self, msg_type, topic, qos_profile, *, event_callbacks=None, **kwargs):
        events = event_callbacks if event_callbacks is not None else _publisher_events()
        return super().create_publisher(msg_type, topic, qos_profile, event_callbacks=events, **kwargs)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, event_callbacks=None, **kwargs):
        if event_callbacks is None:
            event_callbacks = _subscription_events(self, self.resolve_topic_name(topic))
        return super().create_subscription(
            msg_type, topic, callback, qos_profile, event_callbacks=event_callbacks, **kwargs
        )

    def create_lifecycle_publisher(self, msg_type, topic, qos_profile, *, event_callbacks=None, **kwargs):
        """LifecycleNode's, with the same default: it calls ``Node.create_publisher`` directly, past the mixin."""
        events = event_callbacks if event_callbacks is not None else _publisher_events()
        return super().create_lifecycle_publisher(msg_type, topic, qos_profile, event_callbacks=events, **kwargs)


def contract_publisher(node, key: str, lifecycle: bool = False):
    """Publisher for the contract topic ``TOPICS[key]`` (its type, relative name and named QoS)."""
    spec = TOPICS[key]
    create = node.create_lifecycle_publisher if lifecycle else node.create_publisher
    return create(spec.msg_type, spec.name, spec.qos)


def contract_subscription(node, key: str, callback: Callable[[Any], None], callback_group=None, raw: bool = False):
    """Subscription to the contract topic ``TOPICS[key]``; in a :class:`SampledInputs` group its reader keeps the
    newest sample only (depth 1: the node wants the latest value, and a backlog would be worked off in full).
    ``raw``: the callback gets the serialized (CDR) bytes, e.g. to refuse a message by its size before it is
    converted to Python (``rclpy.serialization.deserialize_message`` then converts it)."""
    spec = TOPICS[key]
    qos = spec.qos
    if isinstance(callback_group, SampledInputs):
        qos = QoSProfile(history=qos.history, depth=1, reliability=qos.reliability, durability=qos.durability)
    return node.create_subscription(spec.msg_type, spec.name, callback, qos, callback_group=callback_group, raw=raw)


class SampledInputs(CallbackGroup):
    """Callback group for latest-value inputs that a node reads only when its timer fires (e.g. 100 Hz odometry
    for a 20 Hz planner): on sim time the executor serves each of them once after every timer call and then only
    within ``window_s`` of sim time before the next one, so the other messages (3 of 5 at 100 Hz / 20 Hz) cost no
    executor wake-up, take and decode; the reader keeps the newest sample meanwhile (depth 1, see
    :func:`contract_subscription`). The node calls :meth:`consumed` at the start of each timer call.

    How it stays fresh: every /clock message wakes the executor, which asks :meth:`can_execute` while it builds
    its wait set; once the timer is due within the window the group opens, the newest sample of each input and
    those stamped at the timer's time (published before that /clock, as sim_node does) are taken, then the
    clock advances and the timer fires with them. With a /clock step longer than the window (a coarse clock),
    the sample taken right after the previous call is used: at most one period old, never none. On the system
    clock, with no timer, or with ``window_s`` = 0 the group is always open: a plain subscription. Messages
    that are overwritten while the group is closed are never decoded, so an invalid one among them is not
    counted as rejected.
    """

    def __init__(self, node, window_s: float):
        super().__init__()
        self._clock = node.get_clock()
        self.window_ns = round(window_s * 1e9)
        self.timer = None  #: the consumer's timer (set by the node whenever it creates one)
        self._taken: set[int] = set()  # ids of the inputs served since the last timer call

    def consumed(self) -> None:
        """The timer fired: serve every input once more (the newest sample), then only within the window."""
        self._taken.clear()

    def _window_open(self) -> bool:
        timer = self.timer
        if timer is None or self.window_ns <= 0 or not self._clock.ros_time_is_active:
            return True
        left = timer.time_until_next_call()
        return left is None or left <= self.window_ns

    def can_execute(self, entity) -> bool:
        return id(entity) not in self._taken or self._window_open()

    def beginning_execution(self, entity) -> bool:
        self._taken.add(id(entity))
        return True

    def ending_execution(self, entity) -> None:
        pass
