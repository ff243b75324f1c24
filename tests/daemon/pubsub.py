"""Waiting on a Publisher and its subscribers in tests: the publisher reads subscriptions
only when polled (imud.publisher.Publisher.poll_subscriptions), as the daemon does; the
waiting itself is imud.harness.wait_for's (AssertionError naming what did not come)."""

from __future__ import annotations

from imud.harness import wait_for


def until(cond, timeout: float = 5.0, pub=None, what: str = "the condition"):
    """cond()'s first true value within ``timeout`` s, polling ``pub``'s subscriptions
    meanwhile when given."""
    def polled():
        if pub is not None:
            pub.poll_subscriptions()
        return cond()
    return wait_for(polled, timeout, what, every=0.01)


def first_message(pub, sub, timeout: float = 5.0):
    """The first message ``sub`` receives while ``pub`` serves its subscription."""
    def polled():
        pub.poll_subscriptions()
        return sub.recv(20)
    return wait_for(polled, timeout, "a message", every=0.0)
