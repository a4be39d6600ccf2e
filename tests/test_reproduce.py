import io
import json

import trainer.jobs
from trainer.reproduce import report, reproduce


def test_tables_are_the_same_on_one_and_two_workers_and_resume_recomputes_nothing(
    tmp_path, monkeypatch
):
    bars = []

    class Recording(trainer.jobs.tqdm):
        def __init__(self, *a, **kw):
            super().__init__(*a, **{**kw, "disable": False, "file": io.StringIO()})
            bars.append(self)

    monkeypatch.setattr(trainer.jobs, "tqdm", Recording)
    kw = dict(train_episodes=1, eval_episodes=2, constants=(1.0,), thresholds=(-10.0,))
    a = reproduce(None, 2, tmp_path / "a", workers=1, **kw)
    # one progress bar for the whole run: 2 policies x 6 learning cells, then per policy
    # 13 evaluations, 3 constants and 1 threshold
    assert len(bars) == 1
    assert bars[0].n == bars[0].total == 2 * 6 + 2 * 13 + 3 + 1
    b = reproduce(None, 2, tmp_path / "b", workers=2, **kw)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    # a finished run reruns from its files: same tables, no file rewritten
    stamp = {p: p.stat().st_mtime_ns for p in (tmp_path / "a").rglob("*.json")}
    again = reproduce(None, 2, tmp_path / "a", workers=1, **kw)
    assert json.dumps(again, sort_keys=True) == json.dumps(a, sort_keys=True)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "a").rglob("*.json")} == stamp
    md = report(a, "blurnav reproduce (test)")
    assert "Table 1" in md and "Table 2" in md and "Fig. 7b" in md
