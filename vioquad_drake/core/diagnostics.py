"""`RunDiagnostics`: what a run's systems report about themselves while it runs, collected by
the run's outputs afterwards: wall times (controller steps, plan solves, VIO frames) and
reports that decide nothing (a controller's failed steps, the autopilot policy's events).

Nothing recorded here feeds back into behaviour: every value that decides what a system does
next lives in its Context. That is what makes one logger safe to share: copies of a Context (a
clone, a second Simulator on the same diagram, a re-run) only mix their reports in it, never
their results. A run that wants a report of its own gives its systems a logger of its own (one
per built diagram); a system built without one records into a private one, so that it also
works on its own (tests, benchmarks).

Records are kept per recording system (by identity, not by name) and key, in the order made.
"""

from __future__ import annotations


class RunDiagnostics:
    """See the module docstring. `source` is the recording system (any object)."""

    def __init__(self):
        self._records: dict[int, tuple[object, dict[str, list]]] = {}

    def _series(self, source, key: str) -> list:
        entry = self._records.get(id(source))
        if entry is None:
            # the source is kept alive with its records, so its id cannot be reused
            entry = self._records[id(source)] = (source, {})
        return entry[1].setdefault(key, [])

    def record(self, source, key: str, value) -> None:
        self._series(source, key).append(value)

    def extend(self, source, key: str, values) -> None:
        self._series(source, key).extend(values)

    def values(self, source, key: str) -> list:
        """A copy of what `source` recorded under `key`, oldest first ([] if nothing)."""
        entry = self._records.get(id(source))
        return list(entry[1].get(key, ())) if entry is not None else []
