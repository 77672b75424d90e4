"""Fire-era kernel profile and launcher for an unpatched, built rcrs-server checkout.

    from tools.kernel import launch
    with launch(rcrs_home, "test", netns=True) as kernel:      # everything connected but our brigades
        ...connect kernel.brigades fire brigades to 127.0.0.1:kernel.port...
        result = kernel.wait()                                  # score, building_term, civilian_term

See README.md beside this file for the profile, the scenarios and the network caveats.
"""

from tools.kernel.errors import (
    ComponentConnectError,
    JavaError,
    KernelError,
    KernelRunError,
    MapFilesError,
    NetnsError,
    NotABuiltCheckoutError,
    ScenarioError,
    StartupError,
)
from tools.kernel.launcher import KernelHandle, KernelResult, free_port_pair, launch, plan_run

__all__ = [
    "ComponentConnectError", "JavaError", "KernelError", "KernelHandle", "KernelResult", "KernelRunError",
    "MapFilesError", "NetnsError", "NotABuiltCheckoutError", "ScenarioError", "StartupError", "free_port_pair", "launch",
    "plan_run",
]
