"""The Python example in docs/user_guide.md runs as written (from the repository root)."""

import re

from conftest import REPO


def test_user_guide_python_blocks_run(monkeypatch, capsys):
    text = (REPO / "docs" / "user_guide.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the user guide has no Python example"
    monkeypatch.chdir(REPO)
    for code in blocks:
        exec(compile(code, "docs/user_guide.md", "exec"), {"__name__": "user_guide"})
    out = capsys.readouterr().out
    assert "ARIMA(" in out and "persistence" in out and "IMU[0]" in out
