"""Study drivers: which cases a study runs, and in what order (the runner executes them).

* :class:`SweepDriver`: every case of a sweep or Monte Carlo at once.
* :class:`BisectionDriver`: a capability study; one bisection per parameter point, each probe
  an ordinary case, the next probe submitted when the previous one's record arrives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from azimuthsim.studies.cases import Case, Resolver
from azimuthsim.studies.spec import Bisection, StudySpec
from azimuthsim.studies.store import CaseRecord


class Driver(Protocol):
    total: int

    def initial(self) -> list[Case]: ...

    def on_result(self, case: Case, rec: CaseRecord) -> list[Case]: ...

    def cases(self) -> list[Case]: ...


class SweepDriver:
    """Every case at once."""

    def __init__(self, cases: list[Case]) -> None:
        unique: dict[str, Case] = {}
        for c in cases:
            unique.setdefault(c.case_id, c)
        self._cases = list(unique.values())
        self.total = len(self._cases)

    def initial(self) -> list[Case]:
        return list(self._cases)

    def on_result(self, case: Case, rec: CaseRecord) -> list[Case]:
        return []

    def cases(self) -> list[Case]:
        return list(self._cases)


def probe_holds(b: Bisection, rec: CaseRecord) -> bool:
    """A probe holds if the case ran and every limited metric is <= its limit (NaN fails)."""
    if not rec.ok:
        return False
    for m, limit in b.limits:
        v = rec.metrics.get(m, math.nan)
        if not v <= limit:
            return False
    return True


@dataclass
class BisectionState:
    point: dict[str, Any]
    low: float  # held (assumed, or shown by a probe)
    high: float  # not held (assumed, or shown by a probe)
    probes: list[tuple[float, Case, CaseRecord | None, bool | None]] = field(default_factory=list)

    @property
    def limit(self) -> float:
        """The largest value shown (or assumed, if no probe held) to hold."""
        return self.low

    @property
    def errors(self) -> int:
        return sum(1 for _, _, r, _ in self.probes if r is not None and not r.ok)


class BisectionDriver:
    """One bisection per parameter point: each probe halves the bracket [low, high]."""

    def __init__(self, spec: StudySpec, resolver: Resolver, points: list[dict[str, Any]]) -> None:
        assert spec.bisection is not None
        self.b: Bisection = spec.bisection
        self.resolver = resolver
        self.states = [BisectionState(p, self.b.low, self.b.high) for p in points]
        self.total = len(points) * self.b.steps
        self._waiting: dict[str, list[int]] = {}

    def _probe(self, i: int) -> Case:
        s = self.states[i]
        value = 0.5 * (s.low + s.high)
        case = self.resolver.case({**s.point, self.b.parameter: value})
        s.probes.append((value, case, None, None))
        self._waiting.setdefault(case.case_id, []).append(i)
        return case

    def initial(self) -> list[Case]:
        return [self._probe(i) for i in range(len(self.states))]

    def on_result(self, case: Case, rec: CaseRecord) -> list[Case]:
        new = []
        for i in self._waiting.pop(case.case_id, []):
            s = self.states[i]
            value, c, _, _ = s.probes[-1]
            held = probe_holds(self.b, rec)
            s.probes[-1] = (value, c, rec, held)
            if held:
                s.low = value
            else:
                s.high = value
            if len(s.probes) < self.b.steps:
                new.append(self._probe(i))
        return new

    def cases(self) -> list[Case]:
        out: dict[str, Case] = {}
        for s in self.states:
            for _, c, _, _ in s.probes:
                out.setdefault(c.case_id, c)
        return list(out.values())
