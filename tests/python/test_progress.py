"""The command line's progress bar and job counting (rpdhmm._progress)."""

from __future__ import annotations

import io

import pytest

from rpdhmm import _progress, cli


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_draws_on_a_terminal_only():
    tty = _Tty()
    bar = _progress.ProgressBar("rpdhmm x", stream=tty)
    assert bar.enabled
    bar.update(1, 4, "stage one")
    bar.detail("jobs 3/10")
    bar.update(4, 4, "done")
    bar.close()
    text = tty.getvalue()
    assert text.startswith("\r") and text.endswith("\n")
    assert "[######------------------] 1/4 stage one" in text
    assert "[########################] 4/4 done" in text
    plain = io.StringIO()
    bar = _progress.ProgressBar("rpdhmm x", stream=plain)
    assert not bar.enabled
    bar.update(1, 2, "x")
    bar.close()
    assert plain.getvalue() == ""
    quiet = _progress.ProgressBar("rpdhmm x", stream=_Tty(), enabled=False)
    quiet.update(1, 2, "x")
    quiet.close()
    assert quiet.stream.getvalue() == ""


def test_quiet_disables_the_bar():
    args = cli.build_parser().parse_args(["inspect", "m.json", "--quiet"])
    assert _progress._bar(args, "inspect").enabled is False


def test_counting_executor_reports_jobs():
    from rpdhmm.learner import SerialExecutor

    seen = []
    ex = _progress._CountingExecutor(SerialExecutor(), lambda d, t: seen.append((d, t)))
    futures = [ex.submit(pow, 2, k) for k in range(3)]
    assert [f.result() for f in futures] == [1, 2, 4]
    assert seen == [(1, 1), (2, 2), (3, 3)]
    ex.shutdown()


def test_the_cli_shows_the_same_bar():
    assert cli.ProgressBar is _progress.ProgressBar
    assert "ProgressBar" in cli.__all__


def test_jobs_stop_the_workers_of_a_block_left_by_an_exception(monkeypatch):
    killed, closed = [], []
    monkeypatch.setattr(_progress._CountingExecutor, "kill_workers",
                        lambda self: killed.append(1))
    bar = _progress.ProgressBar("rpdhmm x", stream=io.StringIO())
    monkeypatch.setattr(bar, "close", lambda: closed.append(1))
    seen = []
    with _progress._jobs(True, lambda d, t: seen.append((d, t)), bar) as ex:
        assert ex.submit(pow, 2, 3).result() == 8
    assert seen == [(1, 1)] and killed == [] and closed == [1]
    with pytest.raises(KeyboardInterrupt), _progress._jobs(True, lambda d, t: None, bar):
        raise KeyboardInterrupt
    assert killed == [1] and closed == [1, 1]
