"""The README's Python example runs as written (matplotlib, Agg backend)."""

import re

from conftest import REPO


def test_readme_example_runs(tmp_path, monkeypatch):
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "README has a Python example"
    code = blocks[0].replace('"models/', f'"{REPO}/models/')
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert (tmp_path / "elbow.png").stat().st_size > 1000
    fit = scope["fit"]
    # The example data were made with thesis Table 5.3's P2 values.
    truth = {"k_m1": 218.0, "b_m1": 0.188, "k_m2": 148.0, "b_m2": 0.192}
    for k, v in truth.items():
        lo, hi = fit.parameters[k]["ci95"]
        assert lo <= v <= hi or abs(fit.values[k] - v) < 0.1 * v, (k, fit.parameters[k], v)
