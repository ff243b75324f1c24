"""Waiting on a Publisher and its subscribers in tests: the publisher reads subscriptions
only when polled (imud.publisher.Publisher.poll_subscriptions), as the daemon does."""

from __future__ import annotations

import time


def until(cond, timeout: float = 5.0, pub=None) -> bool:
    """cond() within ``timeout`` s, polling ``pub``'s subscriptions meanwhile when given."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pub is not None:
            pub.poll_subscriptions()
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def first_message(pub, sub, timeout: float = 5.0):
    """The first message ``sub`` receives while ``pub`` serves its subscription, or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pub.poll_subscriptions()
        m = sub.recv(20)
        if m is not None:
            return m
    return None
