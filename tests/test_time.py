"""GPS time arithmetic and the other systems' time scales."""

import datetime as dt

import pytest

from gnss.time import (GPSTime, bdt_to_gpst, glonass_tod_to_gpst, leap_seconds, parse_time_hint,
                       resolve_tow, resolve_week)


def test_gps_epoch_and_known_dates():
    assert GPSTime.from_datetime(dt.datetime(1980, 1, 6)) == GPSTime(0, 0.0)
    # 2018-07-15 00:00 GPST is the start of GPS week 2010 (the STR logs' rollover)
    assert GPSTime.from_datetime(dt.datetime(2018, 7, 15)) == GPSTime(2010, 0.0)
    # 2026-04-13 (pygnssutils log): week 2414, Monday
    t = GPSTime.from_datetime(dt.datetime(2026, 4, 13, 14, 28, 7))
    assert t.week == 2414 and t.tow == pytest.approx(86400 + 14 * 3600 + 28 * 60 + 7)
    assert t.to_datetime() == dt.datetime(2026, 4, 13, 14, 28, 7)


def test_normalisation_and_arithmetic():
    t = GPSTime(2009, 604799.5) + 1.0
    assert t == GPSTime(2010, 0.5)
    assert GPSTime(2010, 0.5) - GPSTime(2009, 604799.5) == pytest.approx(1.0)
    assert GPSTime(2010, -1.0) == GPSTime(2009, 604799.0)


def test_leap_seconds_and_utc():
    assert leap_seconds(dt.datetime(2016, 12, 31)) == 17
    assert leap_seconds(dt.datetime(2017, 1, 1)) == 18
    assert leap_seconds(dt.datetime(2005, 4, 2)) == 13
    u = dt.datetime(2025, 8, 28, 17, 30, 21)
    assert GPSTime.from_utc(u).to_datetime() == u + dt.timedelta(seconds=18)
    assert GPSTime.from_utc(u).to_utc() == u


def test_tow_resolution_across_rollover():
    near = GPSTime(2009, 604790.0)
    assert resolve_tow(5.0, near) == GPSTime(2010, 5.0)
    assert resolve_tow(604780.0, GPSTime(2010, 3.0)) == GPSTime(2009, 604780.0)


def test_truncated_weeks():
    near = GPSTime(2009, 0.0)
    assert resolve_week(2009 % 1024, 1024, near) == 2009           # GPS 10-bit
    assert resolve_week(985, 1024, None) == 2009                   # the system clock's era
    # without a reference: the latest week not after the current one (+1), as RTKLIB's
    # adjgpsweek: a 2009-12 log (week 1563) read in 2026 (week 2450) is not dated 2029 (2587)
    assert resolve_week(1563 % 1024, 1024, None, now_week=2450) == 1563
    assert resolve_week(1563 % 1024, 1024, None, now_week=2587) == 2587
    assert resolve_week(2450 % 1024, 1024, None, now_week=2450) == 2450
    assert resolve_week(2451 % 1024, 1024, None, now_week=2450) == 2451   # the week's slack
    assert resolve_week(2452 % 1024, 1024, None, now_week=2450) == 2452 - 1024
    assert resolve_week(653, 8192, None, offset=1356, now_week=2450) == 2009
    assert resolve_week((2009 - 1024) % 4096, 4096, near, offset=1024) == 2009   # Galileo
    assert resolve_week(653, 8192, near, offset=1356) == 2009      # BeiDou week 653


def test_beidou_and_glonass_time():
    # BDT = GPST - 14 s; BDT week 0 = GPS week 1356
    assert bdt_to_gpst(653, 604786.0) == GPSTime(2010, 0.0)
    # GLONASS = UTC + 3 h: 03:00:00 Moscow on Sunday 2018-07-15 = 00:00:00 UTC = 00:00:18 GPST
    near = GPSTime(2010, 10.0)
    assert glonass_tod_to_gpst(0, 3 * 3600.0, near) == GPSTime(2010, 18.0)
    assert glonass_tod_to_gpst(None, 3 * 3600.0, near) == GPSTime(2010, 18.0)
    # 02:59:50 Moscow Sunday is still Saturday 23:59:50 UTC = 00:00:08 GPST Sunday
    assert glonass_tod_to_gpst(None, 3 * 3600.0 - 10, near) == GPSTime(2010, 8.0)


def test_time_hint_parsing():
    assert parse_time_hint("2018-07-14") == GPSTime.from_datetime(dt.datetime(2018, 7, 14))
    assert parse_time_hint("2012/10/14 12:00:00").tow == pytest.approx(12 * 3600)
    with pytest.raises(ValueError, match="time hint"):
        parse_time_hint("14.07.2018")
