"""``coopland fly``: the cooperative landing flown on a real autopilot over MAVLink.

Rooms: ``link`` (the pymavlink connection, reconnects), ``telemetry`` (validated samples),
``clock`` (runtime clock, time-stamp alignment), ``frames`` (NED/FRD <-> ENU/FLU),
``autopilot`` / ``mapping`` (modes, M100 commands as SET_ATTITUDE_TARGET), ``vehicle`` (the
supervisor's VehicleInterface, hand-back), ``platform`` (where the platform's state comes from),
``estimator`` (telemetry into the cooperative EKF), ``preflight`` (streams, readiness, arming,
take-off), ``runtime`` (the real-time loop and its failsafes), ``flightlog`` / ``report``.
Importing this package loads pymavlink only through the modules that need it.
"""
