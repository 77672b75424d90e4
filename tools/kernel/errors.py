"""Errors of the kernel launcher: one clear message each, never a deep traceback."""

from __future__ import annotations


class KernelError(Exception):
    """Base class: something about the rcrs-server checkout, map, scenario or run went wrong."""


class NotABuiltCheckoutError(KernelError):
    """RCRS_HOME is not an rcrs-server checkout built with its own tooling (no jars/ or lib/)."""


class JavaError(KernelError):
    """Java is missing or too old for the checkout."""


class MapFilesError(KernelError):
    """A map directory lacks a file the kernel needs (map.gml, config/kernel.cfg, ...)."""


class ScenarioError(KernelError):
    """A scenario names ids that are not buildings/roads of the map, or slots nothing will fill."""


class ComponentConnectError(KernelError):
    """A simulator, the kernel or the civilians did not come up; the message ends with its log tail."""


class StartupError(KernelError):
    """A component joined after the kernel had started stepping, or a connect time too short for the map."""


class KernelRunError(KernelError):
    """The run itself failed: the kernel died, stopped early, or left no score."""


class NetnsError(KernelError):
    """A loopback-only network namespace could not be entered on this platform."""
