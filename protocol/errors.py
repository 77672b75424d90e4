"""One error family for everything malformed the protocol layer can meet.

Every error names what was at fault (frame, message, component, property, trace line) in its text, and
keeps the pieces as attributes so callers can report them without parsing the message.
"""

from __future__ import annotations


class ProtocolError(Exception):
    """Base class: anything malformed on the wire, in a trace file, or in a config value."""


class FrameError(ProtocolError):
    """The byte stream does not split into frames: hostile length prefix, stream ending inside a frame."""


class MessageError(ProtocolError):
    """A frame's payload is not a valid message of the protocol."""


class DecodeError(MessageError):
    """A payload could not be decoded: broken protobuf, missing/mistyped component, bad property value."""


class EncodeError(MessageError):
    """A message could not be encoded: a value out of range or of the wrong type."""


class ConfigError(ProtocolError, KeyError):
    """A config key is missing or its value does not have the requested type."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class TraceError(ProtocolError):
    """An `rcrs-trace/1` file is unreadable, truncated or breaks the format."""
