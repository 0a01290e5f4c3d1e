"""The README's numbers cannot drift: its generated blocks equal what benchmarks/readme_numbers.py makes
from the committed results files, and the check count it quotes is the number of checks run_validation
returns."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("readme_numbers", ROOT / "benchmarks" / "readme_numbers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _readme_count() -> int:
    m = re.search(r"<!-- numbers:validate-count -->(\d+)<!-- /numbers:validate-count -->", (ROOT / "README.md").read_text())
    assert m, "README.md: no validate-count block"
    return int(m.group(1))


def test_readme_blocks_equal_the_results_files():
    """Every numbers block of the README is what the script generates from the committed files, and
    every block has its file (none is left empty)."""
    rn = _script()
    text = rn.README.read_text(encoding="utf-8")
    values = rn.blocks()
    names = rn.block_names(text)
    assert {"validate-count", "validate-table", "case-study", "run-timing"} <= set(names)
    assert set(names) <= set(values), f"blocks without a results file: {sorted(set(names) - set(values))}"
    assert rn.render(text, values) == text, "README.md is out of date: run python benchmarks/readme_numbers.py"
    assert "benchmarks/readme_numbers.py" in (ROOT / "benchmarks" / "RESULTS.md").read_text()


def test_render_replaces_only_the_blocks():
    """A block's body is replaced; the text around it is kept."""
    rn = _script()
    text = "a <!-- numbers:x -->old<!-- /numbers:x --> b <!-- numbers:y -->keep<!-- /numbers:y -->"
    assert rn.render(text, {"x": "new"}) == "a <!-- numbers:x -->new<!-- /numbers:x --> b <!-- numbers:y -->keep<!-- /numbers:y -->"


def test_validate_json_lists_every_check_of_a_quick_run():
    """The quick validation (every group but the 5 s closed loop) gives no check that
    benchmarks/validate.json lacks: a new check makes this fail until the file and README are regenerated."""
    from wamhand_warp.tools.validate import run_validation

    v = json.loads((ROOT / "benchmarks" / "validate.json").read_text())
    assert v["count"] == len(v["checks"]) == _readme_count() and not v["quick"]
    quick = {r.name for r in run_validation(quick=True, echo=None)}
    assert quick <= {r["name"] for r in v["checks"]}, sorted(quick - {r["name"] for r in v["checks"]})


@pytest.mark.slow
def test_readme_check_count_is_what_run_validation_returns():
    """The full validation returns exactly the number of checks the README quotes."""
    from wamhand_warp.tools.validate import run_validation

    assert len(run_validation(quick=False, echo=None)) == _readme_count()
