"""The worked example of docs/temperature.md runs as written (from the repository root)."""

import re

from conftest import REPO


def test_temperature_doc_example_runs(monkeypatch, capsys):
    text = (REPO / "docs" / "temperature.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "docs/temperature.md has no Python example"
    monkeypatch.chdir(REPO)
    for code in blocks:
        exec(compile(code, "docs/temperature.md", "exec"), {"__name__": "temperature_doc"})
    out = capsys.readouterr().out
    assert "ThermalDrift(method='select'" in out and "INS_TCAL1_" in out
    err = float(re.search(r"ArduPilot's correction vs the curve: (\S+) rad/s", out).group(1))
    assert err < 1e-9
