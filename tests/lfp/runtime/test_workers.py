"""Worker processes: jobs run once what they need has finished, failures are named, and every
running job's latest output is shown while it runs."""

import sys
import time

import pytest

from lfp_baxter.lfp.runtime.job_graph import Job, WorkerError, run_jobs


def _python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def _stamp(path, text="", sleep=0.0):
    # Writes when it started and ended, prints progress the way tqdm does (\r updates).
    return _python(f"import time, sys; open({str(path)!r}, 'a').write(f'start {{time.time()}}\\n'); "
                   f"[print(f'step {{k}}', end='\\r', flush=True) or time.sleep({sleep}) for k in range(3)]; "
                   f"print({text!r}); open({str(path)!r}, 'a').write(f'end {{time.time()}}\\n')")


def _times(path):
    return {line.split()[0]: float(line.split()[1]) for line in path.read_text().splitlines()}


def test_a_job_starts_only_after_what_it_needs(tmp_path, capsys):
    a, b, c = (tmp_path / n for n in "abc")
    jobs = [Job("c", _stamp(c, "c done"), tmp_path / "c.log", needs=("a", "b")),
            Job("a", _stamp(a, "a done", 0.2), tmp_path / "a.log"),
            Job("b", _stamp(b, "b done", 0.1), tmp_path / "b.log")]
    started, finished = [], []
    run_jobs(jobs, workers=2, threads=1, every_s=0.2, on_start=lambda j: started.append(j.label),
             on_done=lambda j: finished.append(j.label))
    assert _times(c)["start"] >= max(_times(a)["end"], _times(b)["end"])
    assert _times(b)["start"] < _times(a)["end"]  # a and b ran side by side
    assert started[-1] == "c" and finished[-1] == "c" and sorted(started) == ["a", "b", "c"]
    assert (tmp_path / "a.log").read_text().endswith("a done\n")
    err = capsys.readouterr().err
    assert "reproduce: a: done in" in err and ": a done" in err


def test_progress_shows_each_running_jobs_latest_line(tmp_path, capsys):
    slow = _python("import time\nfor k in range(8):\n    print(f'epoch {k}/8', end='\\r', flush=True); time.sleep(0.15)\n")
    run_jobs([Job("train x", slow, tmp_path / "x.log")], workers=1, threads=1, every_s=0.3)
    status = [line for line in capsys.readouterr().err.splitlines() if "train x: epoch" in line]
    assert len(status) >= 2 and status[0] != status[-1]  # shown as it went, not only at the end


def test_a_failed_job_is_named_and_what_needs_it_never_starts(tmp_path, capsys):
    marker = tmp_path / "never"
    jobs = [Job("bad", _python("import sys; print('boom'); sys.exit(3)"), tmp_path / "bad.log"),
            Job("after", _python(f"open({str(marker)!r}, 'w')"), tmp_path / "after.log", needs=("bad",)),
            Job("fine", _python("print('ok')"), tmp_path / "fine.log")]
    with pytest.raises(WorkerError, match="bad failed, see .*bad.log; after failed"):
        run_jobs(jobs, workers=2, threads=1)
    assert not marker.exists()
    err = capsys.readouterr().err
    assert "bad: FAILED (exit 3)" in err and ": boom" in err and "after: not started" in err


def test_jobs_must_need_only_each_other(tmp_path):
    with pytest.raises(ValueError, match="unknown \\['ghost'\\]"):
        run_jobs([Job("a", _python(""), tmp_path / "a.log", needs=("ghost",))], workers=1, threads=1)


def test_an_interrupted_run_stops_its_workers(tmp_path):
    # A job that never ends; the pool is interrupted from its on_start callback.
    marker = tmp_path / "alive"
    forever = _python(f"import time\nwhile True:\n    open({str(marker)!r}, 'w').write(str(time.time())); time.sleep(0.05)")

    def interrupt(job):
        time.sleep(0.5)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_jobs([Job("forever", forever, tmp_path / "f.log")], workers=1, threads=1, on_start=interrupt)
    time.sleep(0.3)
    last = marker.stat().st_mtime
    time.sleep(0.3)
    assert marker.stat().st_mtime == last  # the worker is gone
