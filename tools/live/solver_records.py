"""What the streams tell the RTK solver besides the epochs, applied as it arrives.

Navigation data (ephemerides, ionosphere, UTC) goes into the session's store; station records
(RTCM 1005/1006/1033) give the base position (unless the options fix it), the receiver types
that GLONASS AR "auto" compares and the antennas of an ANTEX model; UBX MON-VER gives receiver
types too. A rover epoch's satellite states and rows are computed as it arrives
(:meth:`SolverRecords.prefetch`) and dropped when a new ephemeris comes before its update,
so the answers are those of computing them in the update.
"""
from __future__ import annotations

import logging

from gnss.io.events import ReceiverInfo, StationInfo
from gnss.models.ephemeris import EphemerisStore, GlonassEphemeris, KeplerEphemeris, KlobucharParams
from gnss.models.ephemeris import UtcParams
from gnss.obs import Epoch
from gnss.rtk import RtkOptions
from gnss.rtk.limits import given_base_far

log = logging.getLogger("coopland.live")

ROLES = ("rover", "base")


class SolverRecords:
    """The records of both streams for ``solver`` (None in single mode: navigation data only).
    ``options``: the session's RtkOptions (None in single mode); ``nav``: its store."""

    def __init__(self, options: RtkOptions | None, nav: EphemerisStore) -> None:
        self.options, self.nav = options, nav
        self.solver = None
        self.prefetched = False                          # a rover epoch's rows wait in the solver
        self.receivers = dict.fromkeys(ROLES)            # from station records (1033)
        self.monver = dict.fromkeys(ROLES)               # from UBX MON-VER
        self._far_told = False                           # --base-pos far from the 1005: said

    def attach(self, solver) -> None:
        self.solver = solver
        self._set_receivers()

    def apply(self, role: str, o) -> None:
        """A non-epoch object of stream ``role``."""
        if isinstance(o, (KeplerEphemeris, GlonassEphemeris)):
            if self.nav.add(o):
                self._nav_changed()
        elif isinstance(o, KlobucharParams):
            if o.source.startswith("BDS"):
                self.nav.iono_bds = self.nav.iono_bds or o
            else:
                self.nav.iono = self.nav.iono or o
        elif isinstance(o, UtcParams):
            self.nav.utc = self.nav.utc or o
        elif isinstance(o, StationInfo):
            self._station(role, o)
        elif isinstance(o, ReceiverInfo) and o.receiver.strip():
            self.monver[role] = o.receiver
            self._set_receivers()

    def prefetch(self, rover: Epoch) -> None:
        """The rover epoch's satellite states, rows and slip detection, computed as it
        arrives: when its base epoch comes later (about every other epoch on a live pair)
        this work is done while waiting instead of after the base arrives; the base's states
        are then moved from these (:meth:`gnss.rtk.RtkSolver.prepare_rover`). The solver uses
        them only if the navigation data did not change in between (:meth:`_nav_changed`
        drops them)."""
        if self.solver is not None:
            self.solver.prepare_rover(rover, self.nav)
            self.prefetched = True

    def _nav_changed(self) -> None:
        """A new ephemeris: a rover epoch prefetched before it is computed again."""
        if self.prefetched and self.solver is not None:
            self.solver.prefetch_rover([], self.nav)
            self.prefetched = False

    def _set_receivers(self) -> None:
        """Receiver types for GLONASS AR "auto", as coopland post takes them: the options'
        rover_receiver / base_receiver, else the station record (RTCM 1033), else UBX
        MON-VER."""
        o = self.options
        if self.solver is not None:
            self.solver.glonass.set_receivers(
                o.rover_receiver or self.receivers["rover"] or self.monver["rover"],
                o.base_receiver or self.receivers["base"] or self.monver["base"])

    def _station(self, role: str, st: StationInfo) -> None:
        sv = self.solver
        if sv is None:
            return
        if role == "base" and st.ecef is not None and self.options.base_pos is None:
            if sv.base_pos is None or tuple(sv.base_pos) != tuple(st.ecef):
                sv.set_base_position(st.ecef, st.station_id)
        elif role == "base" and st.ecef is not None and not self._far_told \
                and self.options.mode != "moving-base":
            why = given_base_far(self.options.base_pos, st.ecef, f"base stream's {st.source}")
            if why:
                self._far_told = True
                log.warning("%s", why)
        if st.receiver and st.receiver.strip():
            self.receivers[role] = st.receiver
            self._set_receivers()
        if st.antenna and st.antenna.strip() and self.options.antex_path is not None:
            sv.set_antennas(**{role: st.antenna})
