"""The flight software as the simulator sees it: a mode, commands to it, and the laws.

Whatever flies, the simulator sees one interface, ``FlightSoftware``:
``.mode``, ``.command_mode(mode, t_s)``, ``.transitions``, ``.refused`` and
``__call__(readings) -> ActuatorCommand``. The ACS is a ``ModeManager`` with
the ``ModeController`` of its laws; any other controller (constant commands,
actuators off, a single law, a user's own) is wrapped by
``as_flight_software`` with a manager that takes every commanded mode.
"""

from __future__ import annotations

from controllers.base import ActuatorCommand, Controller, SensorReadings
from controllers.mode_manager import MODES, ModeManager


class CommandedModes:
    """A mode manager that accepts every commanded mode and never changes one itself.

    What a plain controller flies under: the mode is the one last commanded
    (the scenario's timeline), logged in ``transitions`` as
    ``{"t_s", "from", "to", "reason"}``; ``refused`` stays empty. Has the
    ``ModeManager`` methods that ``FlightSoftware`` calls.
    """

    def __init__(self, initial_mode: str):
        if initial_mode not in MODES:
            raise ValueError(f"initial_mode = {initial_mode!r} is not allowed: expected one of "
                             + ", ".join(map(repr, MODES)))
        self.mode = initial_mode
        self.transitions: list[dict] = []
        self.refused: list[dict] = []

    def command(self, mode: str, t_s: float, reason: str = "commanded") -> bool:
        """Switch to ``mode`` (logged unless already in force); always True."""
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r} is not allowed: expected one of "
                             + ", ".join(map(repr, MODES)))
        if mode != self.mode:
            self.transitions.append({"t_s": t_s, "from": self.mode, "to": mode, "reason": reason})
            self.mode = mode
        return True

    def update(self, readings: SensorReadings) -> str:
        """The mode for this step: the one commanded."""
        return self.mode


class FlightSoftware:
    """A mode manager and the controller that flies its mode, as one ``Controller``.

    Each control step the manager applies automatic transitions and fail-safes
    to the readings, then ``laws(readings, mode)`` maps them to commands.
    Commanded transitions (the scenario's timeline, i.e. the ground) arrive
    through ``command_mode``; a command the manager refuses is logged in
    ``refused``, not raised: a bad ground command must not crash the spacecraft.

    Parameters
    ----------
    manager
        A ``ModeManager``, or a ``CommandedModes`` for a controller without one.
    laws
        ``laws(readings, mode) -> ActuatorCommand``: a ``ModeController``, or any
        ``controllers.base.Controller``.
    """

    def __init__(self, manager: ModeManager | CommandedModes, laws: Controller):
        self.manager = manager
        self.laws = laws

    @property
    def mode(self) -> str:
        return self.manager.mode

    @property
    def transitions(self) -> list[dict]:
        return self.manager.transitions

    @property
    def refused(self) -> list[dict]:
        return self.manager.refused

    def command_mode(self, mode: str, t_s: float, reason: str = "commanded") -> bool:
        """Ask for ``mode`` at ``t_s`` [s]; True when it is in force afterwards."""
        return self.manager.command(mode, t_s, reason)

    def __call__(self, readings: SensorReadings, mode: str | None = None) -> ActuatorCommand:
        return self.laws(readings, self.manager.update(readings))


def as_flight_software(controller: Controller, initial_mode: str) -> FlightSoftware:
    """``controller`` behind the ``FlightSoftware`` interface.

    A ``FlightSoftware`` is returned as it is (it has its own mode, and
    ``initial_mode`` is not used); any other controller is wrapped with a
    ``CommandedModes`` starting in ``initial_mode``.
    """
    if isinstance(controller, FlightSoftware):
        return controller
    return FlightSoftware(CommandedModes(initial_mode), controller)
