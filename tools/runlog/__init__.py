"""Run logs: record a firmware run tick by tick, read it back, replay it.

``attach`` records a session, ``reader`` reads a log, ``replay`` re-runs the
firmware against one; the directory's layout is in ``layout``.
"""
