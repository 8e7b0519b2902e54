"""Ray's own INFO lines stay off standard error, where they would break the sweep's bar."""

from __future__ import annotations

import logging

import centroid_gym._ray as sweep


class FakeRay:
    """Records ``ray.init``'s options (no Ray started)."""

    def __init__(self) -> None:
        self.calls: list[dict] = []

    def is_initialized(self) -> bool:
        return bool(self.calls)

    def init(self, **kwargs) -> None:
        self.calls.append(kwargs)


def test_ray_is_started_with_its_logging_below_warnings_off(monkeypatch):
    for address in (None, "auto"):
        fake = FakeRay()
        monkeypatch.setattr(sweep, "import_ray", lambda fake=fake: fake)
        assert sweep._connect(address, 2) is fake
        (options,) = fake.calls
        assert options["logging_level"] == logging.WARNING  # no "Started a local Ray instance" line
        assert options["log_to_driver"] is True  # the jobs' own output and errors still show
        assert options["address"] == ("local" if address is None else address)
        sweep._connect(address, 2)  # an open session is reused, not started again
        assert len(fake.calls) == 1
