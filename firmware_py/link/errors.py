"""Typed errors of the MAVLink link; each message says what the user must do."""
from __future__ import annotations


class LinkError(Exception):
    """Base of every error of the MAVLink link."""


class LinkUrlError(LinkError, ValueError):
    """A connection string that pymavlink (or the HAL) cannot open as given."""


class LinkOpenError(LinkError):
    """The transport named by a valid connection string could not be opened."""


class SigningKeyError(LinkError):
    """The signing key file is missing, unreadable, unsafe or empty (its content is never shown)."""
