import time

from grass_app.workers import TaskRunner


def test_results_errors_and_cancel(qtbot):
    from core.errors import GrassFormatError

    runner = TaskRunner()
    got, errs, cancelled, parts = [], [], [], []
    runner.start(lambda ctx: (ctx.partial(1), 7)[1], "ok", on_done=got.append, on_partial=parts.append)
    runner.start(lambda ctx: (_ for _ in ()).throw(GrassFormatError("bad thing", "f.npz")), "bad", on_error=errs.append)
    runner.start(lambda ctx: 1 / 0, "crash", on_error=errs.append)

    def slow(ctx):
        for i in range(1000):
            ctx.check()
            ctx.progress(i, 1000)
            time.sleep(0.01)
        return "finished"

    t = runner.start(slow, "slow", on_done=got.append, on_cancel=lambda: cancelled.append(1))
    qtbot.waitUntil(lambda: len(got) == 1 and len(errs) == 2, timeout=10_000)
    assert runner.busy()
    t.cancel()
    qtbot.waitUntil(lambda: bool(cancelled), timeout=10_000)
    assert got == [7] and parts == [1]
    assert "bad thing" in errs[0] or "bad thing" in errs[1]
    assert any("ZeroDivisionError" in e for e in errs)
    assert runner.shutdown() and not runner.running


def _slow(tag, steps=30):
    def fn(ctx):
        for _ in range(steps):
            ctx.check()
            time.sleep(0.01)
        return tag
    return fn


def test_cancel_all_leaves_tasks_that_may_not_be_cancelled(qtbot):
    runner = TaskRunner()
    got, cancelled = [], []
    runner.start(_slow("model"), "Loading the model", on_done=got.append, on_cancel=lambda: cancelled.append("model"),
                 cancellable=False)
    runner.start(_slow("thumbs"), "Thumbnails", on_done=got.append, on_cancel=lambda: cancelled.append("thumbs"))
    assert runner.can_cancel()
    runner.cancel_all()  # as at shutdown, less what may not be stopped
    qtbot.waitUntil(lambda: len(got) + len(cancelled) == 2, timeout=10_000)
    assert got == ["model"] and cancelled == ["thumbs"]
    assert not runner.can_cancel() and runner.shutdown()


def test_cancel_stops_the_newest_task_shown_and_nothing_else(qtbot):
    runner = TaskRunner()
    got, cancelled = [], []
    for tag, quiet in (("thumbnails", False), ("prefetch", True), ("sampling", False)):
        runner.start(_slow(tag, 40), tag, on_done=got.append, on_cancel=lambda tag=tag: cancelled.append(tag),
                     quiet=quiet)
    assert runner.current_title() == "sampling"
    assert runner.cancel_current().title == "sampling"
    assert runner.current_title() == "thumbnails" and runner.can_cancel()
    qtbot.waitUntil(lambda: len(got) + len(cancelled) == 3, timeout=10_000)
    assert cancelled == ["sampling"] and sorted(got) == ["prefetch", "thumbnails"]
    assert runner.shutdown()


def test_requests_the_newest_that_succeeds_wins():
    from grass_app.workers import Requests

    r = Requests()
    a, b, c = r.start(), r.start(), r.start()
    assert r.succeeded(a, "A") is None and r.pending()  # b and c still pending: A waits
    assert r.failed(c) is None  # b still pending
    assert r.succeeded(b, "B") == "B" and r.adopted == b  # the newest left: taken
    assert not r.pending() and r.settle() is None  # nothing new to take
    d, e = r.start(), r.start()
    assert r.succeeded(d, "D") is None  # e pending
    assert r.failed(e) == "D"  # e failed: the one before it, which waited, is taken
    assert r.succeeded(a, "late A") is None and r.adopted == d  # older than the one taken: dropped
    f = r.start()
    assert r.failed(f) is None and not r.pending() and r.adopted == d  # all failed: D stays


def test_a_task_started_after_shutdown_never_runs(qtbot):
    """A timer that fires while the window closes must not leave work behind the pool's wait."""
    runner = TaskRunner()
    assert runner.shutdown()
    ran = []
    task = runner.start(lambda ctx: ran.append(1), "late", on_done=ran.append)
    qtbot.wait(100)
    assert task._cancel.is_set() and not runner.running and ran == [] and runner.pool.activeThreadCount() == 0
