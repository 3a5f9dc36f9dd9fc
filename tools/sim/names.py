"""The names ``coopland sim`` offers, importable without numpy or the simulator, so that
``coopland sim --help`` lists them in milliseconds (issue 22; see ``tools.cli``).

``CONTROLLERS`` and ``PLANTS`` are defined here only (``tools.sim.controllers`` and
``tools.sim.fixedwing.scenario`` take them from here). A scenario is built in
``tools.sim.scenarios.SCENARIOS`` / ``tools.sim.fixedwing.scenario.FIXEDWING_SCENARIOS``: add
its name here too -- tests/test_cli_startup.py fails until both agree."""

CONTROLLERS = ("mpc", "vhmpc", "dmpc", "pd", "mpc-hold")
PLANTS = ("auto", "model", "jsbsim")
QUAD_SCENARIOS = ("quad-boat", "quad-boat-waves-gust", "quad-boat-commloss", "quad-boat-commloss-long",
                  "quad-boat-commloss-2.5s", "quad-boat-commloss-2.5s-stop")
FIXEDWING_SCENARIOS = ("fixedwing-car",)
