"""Issue 28: a long step without progress of its own (contact certify) prints lines on
stderr, periodic ones when it runs long, none with --json."""

from __future__ import annotations

import io
import time

import pytest

from hydroqft.cli import main
from hydroqft.cli.common import heartbeat


def test_heartbeat_lines():
    out = io.StringIO()
    with heartbeat("work", interval=0.05, stream=out):
        time.sleep(0.28)
    lines = out.getvalue().splitlines()
    assert lines[-1].startswith("work: done in ")
    beats = [ln for ln in lines if ln.endswith(" s elapsed")]
    assert 3 <= len(beats) <= 6, lines            # one every 0.05 s of 0.28 s
    silent = io.StringIO()
    with heartbeat("work", enabled=False, stream=silent):
        pass
    assert silent.getvalue() == ""
    quick = io.StringIO()
    with heartbeat("work", interval=10.0, stream=quick):
        pass
    assert quick.getvalue() == ""                  # nothing within the first interval


@pytest.mark.parametrize("json_flag", [False, True])
def test_certify_prints_progress_unless_json(monkeypatch, capsys, json_flag):
    import hydroqft.contact.certificate.report as report
    import hydroqft.progress as progress

    class Stop(Exception):
        pass

    def slow(*args, **kwargs):
        time.sleep(0.25)
        raise Stop

    monkeypatch.setattr(report, "certify_contact", slow)
    monkeypatch.setattr(progress, "LINE_INTERVAL_S", 0.05)
    with pytest.raises(Stop):
        main(["contact", "certify", *(["--json"] if json_flag else [])])
    err = capsys.readouterr().err
    if json_flag:
        assert "certifying" not in err
    else:
        assert err.startswith("certifying table6.1: 0 s elapsed\n")
        assert err.count("s elapsed") >= 2
