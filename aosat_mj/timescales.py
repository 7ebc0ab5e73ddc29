"""Calendar time to the scales the models read: Julian date and decimal year (UTC used as UT1)."""

from __future__ import annotations

import datetime

import numpy as np

from aosat_mj.constants import JD_J2000


def julian_date(year, month, day, hour=0, minute=0, second=0.0):
    """Julian date [day] of a Gregorian calendar date and time.

    Vallado Algorithm 14, valid for 1900 to 2100. The time scale of the
    result is that of the input (here UTC, used as UT1). A double holds a
    JD to about 40 microseconds.
    """
    return (367 * year - (7 * (year + (month + 9) // 12)) // 4 + (275 * month) // 9
            + day + 1721013.5 + ((second / 60.0 + minute) / 60.0 + hour) / 24.0)


def julian_date_from_iso(text: str) -> float:
    """Julian date [day] of an ISO 8601 time with its zone, e.g. "2027-01-01T12:00:00Z".

    The time is converted to UTC (used as UT1). A time without a zone is
    refused rather than guessed.
    """
    moment = datetime.datetime.fromisoformat(text)
    if moment.tzinfo is None:
        raise ValueError(f"time {text!r} has no zone: write it as UTC, e.g. '{text}Z'")
    t = moment.astimezone(datetime.timezone.utc)
    return julian_date(t.year, t.month, t.day, t.hour, t.minute,
                       t.second + 1e-6 * t.microsecond)


def decimal_year_from_jd(jd):
    """Decimal year of a Julian date: 2000.0 + Julian years since J2000.0.

    Good to a day, which is all the field's secular variation needs
    (12.6 nT/yr moves by 0.03 nT in a day).
    """
    return (2000.0 + (np.asarray(jd, dtype=float) - JD_J2000) / 365.25)[()]
