"""The documentation: the site builds with no broken link, the reference is the code's, the README stays short.

The MAVLink reference (docs/reference/mavlink.md) is written by hand, and checked here against the vehicle's
own tables: the messages its receiver dispatches, the streams it schedules, the replies its link code
builds, its commands, modes and mission items. The command-line and parameter pages are generated
(tests/docs_reference.py) and must equal what the code generates now.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from docs_reference import CLI_PAGE, PARAMETERS_PAGE, cli_reference, parameters_reference

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
MAVLINK_PAGE = DOCS / "reference" / "mavlink.md"
RESULTS = DOCS / "results"
README_LIMIT = 12_000


def test_the_site_builds_strictly(tmp_path):
    """A broken link, a missing page, a page left out of the navigation or a bad snippet fails the build."""
    import os

    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
                           cwd=REPO, capture_output=True, text=True, timeout=300,
                           env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert build.returncode == 0, build.stderr[-3000:]
    page = (tmp_path / "site" / "reference" / "mavlink" / "index.html").read_text()
    assert "MAV_CMD_PREFLIGHT_CALIBRATION" in page
    vehicle_file = (tmp_path / "site" / "reference" / "vehicle-file" / "index.html").read_text()
    assert "mass_kg" in vehicle_file  # the snippet of the packaged file was included
    api = (tmp_path / "site" / "reference" / "python" / "index.html").read_text()
    assert "run_batch" in api and "load_flight" in api  # mkdocstrings rendered the public functions


def _sections(text: str) -> dict[str, str]:
    parts = re.split(r"^## (.+)$", text, flags=re.M)
    return {parts[i].strip(): parts[i + 1] for i in range(1, len(parts), 2)}


def _first_column(section: str) -> list[str]:
    return re.findall(r"^\| `([A-Z0-9_]+)` \|", section, flags=re.M)


def _rows(section: str) -> list[list[str]]:
    return [[cell.strip() for cell in line.strip().strip("|").split("|")]
            for line in section.splitlines() if re.match(r"^\| `[A-Z0-9_]+` \|", line)]


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    from lanes import LANE

    from sitl.model.config import load_config
    from sitl.process.runtime import Sitl, SitlSettings

    sitl = Sitl(load_config(), SitlSettings(instance=LANE.instance(0), zenoh=False, flight_log=False,
                                            storage_dir=tmp_path_factory.mktemp("storage")))
    yield sitl
    sitl.shutdown()


def _sent_by_the_link_code() -> set[str]:
    """Every message the vehicle's link code builds (``MAVLink_x_message(...)``), plus the two it defines."""
    names = set()
    for source in (REPO / "sitl" / "link").glob("*.py"):
        names |= {n.upper() for n in re.findall(r"MAVLink_([a-z0-9_]+)_message\(", source.read_text())}
    return names | {"COMPONENT_METADATA", "COMPONENT_INFORMATION"}


def test_the_mavlink_reference_lists_exactly_what_the_vehicle_handles_sends_and_answers(vehicle):
    from pymavlink.dialects.v20 import common as mavlink

    from sitl.contract.mission_items import MISSION_COMMANDS
    from sitl.contract.modes import Mode
    from sitl.link.streams import DEFAULT_RATES_HZ

    sections = _sections(MAVLINK_PAGE.read_text())
    handled = _first_column(sections["Messages the vehicle handles"])
    assert len(handled) == len(set(handled))
    assert set(handled) == set(vehicle.server.receiver.routes) | {"HIL_ACTUATOR_CONTROLS"}  # the pacer's grants

    sent = sections["Messages the vehicle sends"]
    streams = [row for row in _rows(sent) if re.fullmatch(r"[\d.]+ Hz|on request", row[1])]
    assert [row[0].strip("`") for row in streams] == list(DEFAULT_RATES_HZ)  # all of them, in the table's order
    for row in streams:
        rate = DEFAULT_RATES_HZ[row[0].strip("`")]
        assert row[1] == (f"{rate:g} Hz" if rate else "on request"), row
    assert set(_first_column(sent)) == _sent_by_the_link_code()

    commands = _first_column(sections["Commands"])
    assert set(commands) == {mavlink.enums["MAV_CMD"][c].name for c in vehicle.server.commands.table}
    assert len(commands) == len(set(commands))

    modes = {row[0].strip("`"): (int(row[1]), int(row[2])) for row in _rows(sections["Modes"])}
    assert modes == {mode.name: mode.value for mode in Mode}
    items = _first_column(sections["Mission items"])
    assert set(items) == {mavlink.enums["MAV_CMD"][c].name for c in MISSION_COMMANDS}


def test_the_command_line_and_parameter_pages_are_the_generated_ones():
    hint = "regenerate with: python tests/docs_reference.py"
    assert CLI_PAGE.read_text() == cli_reference(), hint
    page = PARAMETERS_PAGE.read_text()
    assert page == parameters_reference(page), hint


def test_the_readme_is_short_and_keeps_the_two_set_up_commands_of_ci():
    readme = (REPO / "README.md").read_text()
    assert len(readme) <= README_LIMIT, f"README.md has {len(readme)} characters, at most {README_LIMIT}"
    commands = re.findall(r"```bash\n(.+?)\n```", readme, flags=re.S)
    install, tests = commands[0], commands[1]
    assert install == "python3 -m venv .venv && . .venv/bin/activate && pip install -e . && bicopter-demo"
    ci = (REPO / ".ci" / "run").read_text()

    def quiet_pip(text: str) -> str:  # .ci/run's pip is quiet; otherwise the commands are the same
        return text.replace("pip install -q ", "pip install ")

    assert quiet_pip(tests) in quiet_pip(ci)


USER_DOCS = [REPO / "README.md", *(p for p in DOCS.rglob("*.md") if RESULTS not in p.parents)]
DIARY = {
    "a date": re.compile(r"\b20\d\d-\d\d-\d\d\b"),
    "a commit hash": re.compile(r"(?<![\w/.-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b"),
    "an issue number": re.compile(r"\bissues? \d+\b|(?<![\w&])#\d+\b", re.I),
    "a diary phrase": re.compile(r"earlier that day|not re-timed|this session|as the demo did before", re.I),
}


@pytest.mark.parametrize("page", USER_DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_user_docs_carry_no_dates_hashes_or_issue_numbers(page):
    """History is CHANGELOG.md's; a results page says when and where it was measured, the others do not."""
    for number, line in enumerate(page.read_text().splitlines(), 1):
        for what, pattern in DIARY.items():
            assert not pattern.search(line), f"{page.relative_to(REPO)}:{number} has {what}: {line.strip()}"


def test_results_pages_say_what_machine_and_command_produced_them():
    pages = list(RESULTS.rglob("*.md"))
    assert {"benchmark.md", "demo.md", "campaigns.md", "report.md"} <= {page.name for page in pages}
    for page in pages:
        text = page.read_text()
        assert re.search(r"[Mm]achine", text) and re.search(r"`bicopter-[a-z]+", text), page


def test_the_code_cites_the_interface_in_the_repository_and_nothing_outside_it():
    outside = ("CONTRACT" + ".md", "../" + "shared")  # spelled apart, so that this file does not match itself
    sources = [path for folder in ("sitl", "gcs_tools", "tests") for path in (REPO / folder).rglob("*.py")]
    for source in sources:
        text = source.read_text()
        assert not any(name in text for name in outside), source
    for module in ("receiver.py", "streams.py", "commands.py"):
        assert "docs/reference/mavlink.md" in (REPO / "sitl" / "link" / module).read_text(), module


def test_the_architecture_page_names_every_module_of_the_tree():
    """The folder tree is the architecture: its diagram names every module."""
    text = (DOCS / "reference" / "architecture.md").read_text()
    modules = [path for package in ("sitl", "gcs_tools") for path in (REPO / package).rglob("*.py")
               if path.name not in ("__init__.py", "__main__.py")]
    missing = [str(path.relative_to(REPO)) for path in modules if not re.search(rf"\b{path.stem}\.py\b", text)]
    assert not missing, f"docs/reference/architecture.md does not name {missing}"


def test_the_zenoh_reference_names_every_series_and_queryable_the_vehicle_has():
    from sitl.contract import zenoh_keys

    text = (DOCS / "reference" / "zenoh.md").read_text()
    keys = set(re.findall(r"`(?:bicopter/<sysid>|\.\.\.)/([a-z]+)`", text))
    source = (REPO / "sitl" / "link" / "zenoh_telemetry.py").read_text()
    queryables = set(re.findall(r'declare_queryable\(f"\{self\.prefix\}/([a-z]+)"', source))
    assert queryables == {"state", "params"}
    assert keys == set(zenoh_keys.SERIES) | queryables
    sizes = {"STATE_FORMAT": "[t_s, x(12)]", "INPUT_FORMAT": "[t_s, u_commanded(4), u_applied(4)]",
             "WIND_FORMAT": "[t_s, w(3)]", "BATTERY_FORMAT": "[t_s, V, A, mAh, remaining]"}
    for name, layout in sizes.items():  # the page's layouts have the formats' lengths
        assert f"`{layout}`" in text
        fields = [re.fullmatch(r"[A-Za-z_]+(?:\((\d+)\))?", item) for item in layout[1:-1].split(", ")]
        assert sum(int(f.group(1) or 1) for f in fields) == int(getattr(zenoh_keys, name)[1:-1]), layout
