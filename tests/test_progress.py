"""The progress contract: tasks go to the reporter of their context; the default logs one line per step."""

import logging

from chil import progress


class _Collect(progress.Reporter):
    def __init__(self):
        self.events = []

    def start(self, t):
        self.events.append(("start", t.name, t.total))

    def update(self, t, note):
        self.events.append(("update", t.done, note))

    def finish(self, t):
        self.events.append(("finish", t.done))


def test_a_task_reaches_the_reporter_of_its_context_also_when_it_raises():
    seen = _Collect()
    with progress.use(seen):
        try:
            with progress.task("sweeps", total=3) as t:
                t.advance()
                t.advance(note="row 1")
                raise RuntimeError("cut")
        except RuntimeError:
            pass
    assert seen.events == [("start", "sweeps", 3), ("update", 1, ""), ("update", 2, "row 1"), ("finish", 2)]
    assert isinstance(progress.current(), progress.LogReporter)  # the block's reporter is gone after it


def test_the_default_reporter_logs_one_line_per_step(caplog):
    with caplog.at_level(logging.INFO, logger="chil.progress"):
        with progress.task("plan", total=2) as t:
            t.advance()
            t.advance()
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0] == "plan: started (2 steps)" and lines[1].startswith("plan: 1/2, about")
    assert lines[2] == "plan: 2/2" and lines[3].startswith("plan: finished in")


def test_bring_up_reports_its_steps():
    """A chip brought up by the default preparation reports the preparation's and the bring-up's steps."""
    import catalogue
    from chil import prepare

    seen = _Collect()
    with progress.use(seen):
        prepare(catalogue.make("paper-spread"))
    names = [e[1] for e in seen.events if e[0] == "start"]
    assert names == ["preparation", "bring-up"]
    notes = [e[2] for e in seen.events if e[0] == "update"]
    assert any(n.startswith("identification:") for n in notes) and any(n.startswith("plan:") for n in notes)
