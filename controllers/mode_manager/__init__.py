"""The ACS mode manager: which control mode flies, when, and why.

A state machine over the paper's modes (concept of operations, Fig. 3, and
docs/physics.md section 7), plus ``off`` for the unpowered flight after
deployment. The simulator calls :meth:`ModeManager.update` once per control
step with the latest :class:`~controllers.base.Navigation`; the
scenario's timeline (or the ground) calls :meth:`ModeManager.command`.
Every change of mode is logged in ``transitions`` with its time and a
human-readable reason; every refused command in ``refused``.

Commanded transitions (``ALLOWED_COMMANDS``; a command to the mode already
in force is a no-op, neither logged nor refused)::

    from \\ to   off  detumble  nominal  spin  despin  safe
    off           .      yes       yes     -      -     yes
    detumble     yes      .        yes     -      -     yes
    nominal      yes     yes        .     yes     -     yes
    spin          -       -         -      .     yes    yes
    despin        -       -        yes     -      .     yes
    safe         yes     yes       yes     -      -      .

Why: spin only from nominal (the paper spins up from rest, aligned, with the
regolith released only after commissioning); a spin ends only through
despin (the wheel holds the spin's momentum: nominal's magnetorquer law
cannot take it out, and ``off`` would leave the wheel spinning the bus) or
through safe; despin only from spin; safe from anywhere; out of safe only
to a non-spinning mode (nominal, detumble, or off), as the paper's safe
mode waits for the ground. ``off`` (actuators off, the ACS not flying a
law) is reachable from the non-spinning modes, for power-down or for
free-motion experiments.

Automatic transitions (``AUTOMATIC_TRANSITIONS``), applied by ``update``:

- detumble -> nominal: |omega_BO| < ``detumble_exit_rate_rad_s`` for
  ``detumble_hold_s`` (Table 1 req. 3);
- despin -> nominal: |omega_BO| < ``despin_exit_rate_rad_s`` for
  ``despin_hold_s``;
- spin -> despin: fail-safes (wheel speed margin, coning, divergence of the
  rate error) and the optional timer ``spin_max_duration_s``;
- despin -> safe: fail-safes while de-spinning (wheel speed above its limit
  and rising, divergence of the rate error);
- nominal, spin, despin -> safe: the attitude determination reports its
  estimate diverged (``Navigation.status == AD_DIVERGED``): these modes' laws
  act on the estimated attitude or on the orbit rate it rotates into the body;
- any mode -> safe: a sensor reading missing or not finite (this includes
  ``off``: both have the actuators off, so it changes no torque, but the
  fault is logged and the ground must command the way out).

Nominal, safe and off have no automatic exit other than that fault path.

The fail-safes and the regolith ledger: the simulator's ledger
records the true coning of the spin, the wheel speed margin and the bed's
shifting inertia every control step. The flight software cannot see the
ledger; its fail-safes act on the same quantities as the spacecraft senses
them: coning from the gyro's rate, the margin from the wheel's tachometer.
A loose bed that tilts the principal axes or spins up the wheel shows in
both, so a fail-safe that fires in the simulation fires on hardware too.

Rates: every check uses omega_BO = omega_BI (the gyro less its estimated
bias) - omega_OI (the onboard ephemeris, turned into body axes by the
estimated attitude), in body axes, the rate the paper's laws act on and drive to their target:
the de-tumble and nominal laws to zero, the spin law to (omega_d, 0, 0).
(With omega_BI instead, a perfect 1 rpm spin would show a coning of
atan(n / omega_d) = 0.62 deg at 400 km, n = 1.13e-3 rad/s, from the orbit
rate alone.) ``update`` does its arithmetic on Python floats, not NumPy
3-vectors: it runs every step (10 Hz for days) and small NumPy calls cost
microseconds each.

Inertia figures quoted below are the stowed-regolith model's
(``aosat-mj info``): Jxx = 0.0351, Jyy = 0.0350, Jzz = 0.0064 kg m^2; the
wheel (RWP015 class) has J = 2.39e-5 kg m^2 and 0.015 N m s at 6000 rpm.
Note Jxx exceeds Jyy by only 0.2 %: a loose bed that shifts 0.25 kg can make
body x the intermediate axis, about which a spin is unstable, which is
what the coning and divergence fail-safes are for.

The package's parts: ``transitions.py`` (the modes, the two tables, the check of a
commanded timeline), ``params.py`` (the thresholds and timers), ``failsafes.py``
(the spin's and the de-spin's fail-safes) and ``manager.py`` (the state machine).

The spin target and the wheel's top speed are not parameters of the manager
but arguments: the first is the spin law's target, the second what the flight
software knows of the wheel, each set in one place of the scenario
(``spin.spin_rate_rpm``, ``flight.wheel_max_speed_rpm``) and handed over by
aosat_mj.flight_software.

Sources: the paper (Nallapu, Shah, Asphaug and Thangavelautham, "Attitude
Control of the Asteroid Origins Satellite 1 (AOSAT 1)": ConOps, Table 1, mode
descriptions), docs/physics.md sections 6, 7 and 9.
"""

from controllers.mode_manager.manager import ModeManager
from controllers.mode_manager.params import ModeManagerParams
from controllers.mode_manager.transitions import ALLOWED_COMMANDS, ATTITUDE_MODES, AUTOMATIC_TRANSITIONS, MODES

__all__ = ["ALLOWED_COMMANDS", "ATTITUDE_MODES", "AUTOMATIC_TRANSITIONS", "MODES", "ModeManager",
           "ModeManagerParams"]
