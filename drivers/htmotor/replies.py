"""Matching replies to requests: latency, lost and late replies, and silence.

The motor's replies carry the request's id and no sequence number, and come
back in order, so a reply is matched to the oldest request of the same
command still waiting. A request unanswered for ``reply_timeout_ns`` is
counted lost; a reply with no request waiting is counted late (its request
had already been counted lost). A reply later than the timeout, while more
requests of its command are waiting, is matched to the next one instead: the
counts stay right, and the latency then reads about the timeout.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Iterable

from drivers.htmotor.state import LatencyStats


class ReplyTracker:
    def __init__(self, codes: Iterable[int], reply_timeout_ns: int, silent_after_ns: int) -> None:
        self.reply_timeout_ns = reply_timeout_ns
        self.silent_after_ns = silent_after_ns
        self.latency = LatencyStats()
        self.replies = 0
        self.lost = 0
        self.late = 0
        self.last_reply_ns: int | None = None
        self._pending: dict[int, deque[int]] = {c: deque() for c in codes}
        self._waiting = 0  # requests in all the queues together
        self._unanswered_since: int | None = None  # the first request sent after the last reply

    def sent(self, code: int, now_ns: int) -> None:
        self._pending[code].append(now_ns)
        self._waiting += 1
        if self._unanswered_since is None:
            self._unanswered_since = now_ns

    def received(self, code: int, now_ns: int) -> int | None:
        """A reply to ``code`` came in: the send time of the request it answers, or None if late."""
        q = self._pending[code]
        self.replies += 1
        self.last_reply_ns = now_ns
        tx = None
        if q:
            tx = q.popleft()
            self._waiting -= 1
            self.latency.add(now_ns - tx)
        else:
            self.late += 1
        self._unanswered_since = now_ns if self._waiting else None
        return tx

    def expire(self, now_ns: int) -> None:
        if not self._waiting:
            return
        limit = now_ns - self.reply_timeout_ns
        for q in self._pending.values():
            while q and q[0] < limit:
                q.popleft()
                self._waiting -= 1
                self.lost += 1

    def silent_for_ns(self, now_ns: int) -> int | None:
        """How long requests have gone unanswered, once that is longer than ``silent_after_ns``."""
        since = self._unanswered_since
        if since is None or now_ns - since <= self.silent_after_ns:
            return None
        return now_ns - since
