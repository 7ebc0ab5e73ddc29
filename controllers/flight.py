"""The flight software as the simulator sees it: navigation, a mode, commands to it, and the laws.

Whatever flies, the simulator sees one interface, ``FlightSoftware``:
``.mode``, ``.command_mode(mode, t_s)``, ``.transitions``, ``.refused``,
``.navigation`` and ``__call__(readings) -> ActuatorCommand``. Each step the
navigator turns the sensors' readings into a ``Navigation`` (the attitude
estimate and the onboard orbit frame), and the mode manager and the laws act
on that, never on the readings alone nor on the truth. An attitude
determination that diverges in de-tumble (which flies on the rates) is started
over there; in the attitude modes the mode manager takes a divergence to safe. The ACS is a
``ModeManager`` with the ``ModeController`` of its laws; any other controller
(constant commands, actuators off, a single law, a user's own) is wrapped by
``as_flight_software`` with a manager that takes every commanded mode.
"""

from __future__ import annotations

from typing import Protocol

from controllers.base import AD_DIVERGED, ActuatorCommand, Controller, Navigation, SensorReadings
from controllers.coil_command import CoilDriver
from controllers.mode_manager import MODES, ModeManager


class Navigator(Protocol):
    """``navigator.update(readings, magnetometer_fresh) -> Navigation``, once per control step;
    ``reset()`` forgets the estimate, so that the next steps start it over.

    ``magnetometer_fresh`` False: the reading carries the coils' field (the duty
    cycle's coils-on window) and must not be used as a measurement.
    """

    def update(self, readings: SensorReadings, magnetometer_fresh: bool = True) -> Navigation: ...

    def reset(self) -> None: ...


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

    def update(self, nav: Navigation) -> str:
        """The mode for this step: the one commanded."""
        return self.mode


class FlightSoftware:
    """A navigator, a mode manager and the controller that flies its mode.

    Each control step the navigator turns the readings into a ``Navigation``
    (kept as ``navigation``), the manager applies automatic transitions and
    fail-safes to it, then ``laws(navigation, mode)`` maps it to commands.
    Commanded transitions (the scenario's timeline, i.e. the ground) arrive
    through ``command_mode``; a command the manager refuses is logged in
    ``refused``, not raised: a bad ground command must not crash the spacecraft.

    Parameters
    ----------
    manager
        A ``ModeManager``, or a ``CommandedModes`` for a controller without one.
    laws
        ``laws(navigation, mode) -> ActuatorCommand``: a ``ModeController``, or
        any ``controllers.base.Controller``.
    navigator
        ``navigator.update(readings) -> Navigation``: the attitude
        determination with the onboard ephemeris, or the simulation's oracle.
    coils
        The magnetorquer driver (``controllers.coil_command.CoilDriver``): it
        realises the laws' commands as dipoles within the coils' limits and
        keeps the coils' own field out of what the software believes it
        measured. The returned command always carries a dipole, never a torque.
    """

    def __init__(self, manager: ModeManager | CommandedModes, laws: Controller, navigator: Navigator,
                 coils: CoilDriver):
        self.manager = manager
        self.laws = laws
        self.navigator = navigator
        self.coils = coils
        self.navigation: Navigation | None = None
        self._step = 0  # control steps flown: the duty cycle's clock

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
        coils, k = self.coils, self._step
        self._step += 1
        b, subtracted = coils.clean_and_field(readings.b_body_t)
        if subtracted is not None:
            readings = readings._replace(b_body_t=b, coil_field_body_t=subtracted)
        nav = self.navigation = self.navigator.update(readings, coils.fresh(k))
        mode = self.manager.update(nav)
        if mode == "detumble" and nav.status == AD_DIVERGED:
            # De-tumble flies on the rates: start the attitude determination over, so that
            # the hand-over to nominal finds an estimate, not a filter diverged for good.
            self.navigator.reset()
        if coils.duty_cycle is not None:
            return coils.cycle(k, lambda: coils.realise(self.laws(nav, mode), nav.b_body_t))
        return coils.realise(self.laws(nav, mode), nav.b_body_t)


def as_flight_software(controller: Controller, initial_mode: str, navigator: Navigator,
                       coils: CoilDriver) -> FlightSoftware:
    """``controller`` behind the ``FlightSoftware`` interface.

    A ``FlightSoftware`` is returned as it is (it has its own mode and
    navigator: ``initial_mode`` and ``navigator`` are not used); any other
    controller is wrapped with a ``CommandedModes`` starting in
    ``initial_mode`` and flies on ``navigator``'s estimate through ``coils``.
    """
    if isinstance(controller, FlightSoftware):
        return controller
    return FlightSoftware(CommandedModes(initial_mode), controller, navigator, coils)
