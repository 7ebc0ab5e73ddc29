"""The truth the spacecraft flies in: its orbit, the Earth's environment along it, the disturbance
torques and the actuators' hardware limits (the sensors' truth models are ``aosat_mj.sensors``).

- ``orbit``: the two-body orbit and the orbit frame O;
- ``environment``: Earth rotation, the Sun, the shadow, the atmosphere;
- ``geomagnetic``: the truth field, IGRF-14 or the tilted dipole;
- ``orbit_environment``: all of it along the orbit, vectorised over the control steps;
- ``disturbances``: gravity gradient, drag, solar pressure, the residual dipole;
- ``actuators``: the magnetorquers' and the wheel's limits.
"""
