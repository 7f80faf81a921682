"""The error ``caudal sim`` stops with: the message says what to do."""


class SimServeError(Exception):
    """The simulator cannot start; the message says what to do."""
