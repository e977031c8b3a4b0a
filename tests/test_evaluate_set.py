"""``sagin.evaluate --set``: evaluation under a changed configuration."""

from __future__ import annotations

import json

from sagin.evaluate import main as evaluate_main


def test_evaluate_set_rejects_a_bad_value_by_key(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("{}\n")
    (run / "run.json").write_text(json.dumps({"algo": "mappo-rbhr-ckm"}))
    (run / "best_model.zip").write_bytes(b"x")
    argv = [str(run), "--set", "scenario.channel.num_realizations=x", "--out", str(tmp_path / "o")]
    assert evaluate_main(argv) == 2
    assert "scenario.channel.num_realizations" in capsys.readouterr().err
