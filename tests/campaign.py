"""The harness of the bad-input campaigns (tests/asap/test_input_campaign.py and
tests/asapbook/test_file_schema.py): a case, what it must do, and how it misbehaves."""

from __future__ import annotations

import re
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Refuse:
    """The call must raise ``exc`` with a message holding ``word`` (a regular expression)."""

    word: str
    exc: type = ValueError


@dataclass(frozen=True)
class Accept:
    """The call must return a value ``check`` accepts."""

    check: Callable[[object], bool] = lambda r: True


@dataclass(frozen=True)
class Case:
    """One case of the campaign: its area, what it checks, the call and what it must do."""

    area: str
    what: str
    make: Callable[[], object]
    expect: Refuse | Accept
    limit: float = 10.0  # seconds
    fails_as: str | None = (
        None  # the class a failed check counts as ("memory"), if not silently wrong
    )


def misbehaviour(case: Case) -> tuple[str | None, str]:
    """``(None, "")`` if the case behaves, else its class of failure and what happened."""
    failure, detail = _misbehaviour(case)
    if failure == "silently wrong" and case.fails_as is not None:
        failure = case.fails_as
    return failure, detail


def _misbehaviour(case: Case) -> tuple[str | None, str]:
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # as the test suite does
            out = case.make()
    except MemoryError:
        return "memory", "MemoryError"
    except Exception as exc:
        elapsed = time.perf_counter() - t0
        if elapsed > case.limit:
            return "slow", f"{type(exc).__name__} after {elapsed:.1f} s: {exc}"[:300]
        if isinstance(case.expect, Accept):
            return "false refusal", f"{type(exc).__name__}: {exc}"[:300]
        if not isinstance(exc, case.expect.exc) or not re.search(case.expect.word, str(exc)):
            return "unhelpful crash", f"{type(exc).__name__}: {exc}"[:300]
        if len(str(exc).split()) < 4:
            return "unhelpful crash", f"not a sentence: {exc}"
        return None, ""
    elapsed = time.perf_counter() - t0
    if isinstance(case.expect, Refuse):
        return "silently wrong", f"returned {type(out).__name__}, a refusal was due"
    try:
        ok = bool(case.expect.check(out))
    except Exception as exc:
        return "silently wrong", f"the check failed: {type(exc).__name__}: {exc}"[:300]
    if not ok:
        return "silently wrong", f"returned {out!r:.200}"
    if elapsed > case.limit:
        return "slow", f"took {elapsed:.1f} s, more than {case.limit} s"
    return None, ""
