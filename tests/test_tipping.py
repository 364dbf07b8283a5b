"""`pushbot evaluate tipping` and the tipped-trial accounting of the planning evaluation."""

from __future__ import annotations

import json

import pytest

from pushbot.cli import main
from pushbot.eval.planning import _stats


@pytest.mark.slow
def test_evaluate_tipping_reports_both_settings(tmp_path, capsys):
    out = tmp_path / "tipping.json"
    assert main(["evaluate", "tipping", "--configs", "1", "--pushes", "1", "--json",
                 str(out)]) == 0  # fmt: skip
    report = json.loads(out.read_text())
    assert report["protocol"]["pushes"] == 69  # one push of one configuration of every shape
    stops, bare = report["variants"]["stops"], report["variants"]["no_stops"]
    assert stops["tipped"] == 0 and stops["max_tilt_deg"] < 10
    change = report["change_of_untipped_outcomes"]["all"]
    assert change["pushes"] == 69 - bare["tipped"] and change["median_mm"] < 0.5
    assert "stops     tipped 0 of 69" in capsys.readouterr().out


def test_a_trial_whose_object_tipped_is_a_failure_and_no_trial_is_null():
    ok = {"success": True, "pushes": 9, "movement": 0.31, "tipped": False}
    planner_tip = {"success": False, "pushes": 14, "movement": 0.2, "tipped": False,
                   "tipped_while_planning": True}  # fmt: skip
    prior_tip = {"success": False, "pushes": 14, "movement": None, "tipped": True}
    stats = _stats([ok, planner_tip, prior_tip], 14)
    assert stats["trials"] == 3 and stats["tipped"] == 2
    assert stats["success_rate"] == 1 / 3 and stats["mean_pushes"] == (9 + 14 + 14) / 3
    assert stats["mean_accumulated_movement_m"] == (0.31 + 0.2) / 2
    empty = _stats([], 14)
    assert empty["success_rate"] is None and empty["trials"] == 0
    from pushbot_base.files import strict_json

    text = strict_json({"a": empty, "b": float("nan")})
    assert "NaN" not in text and json.loads(text)["b"] is None
