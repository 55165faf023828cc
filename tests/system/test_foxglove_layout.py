"""The shipped Foxglove layout names only topics and fields that fesrl's episode logs have, with honest labels.

Each scenario's tab is checked against a real short episode of that scenario, logged by the code ``fesrl eval``
runs (``build_env`` from the composed config, ``logged_episode``) and read back with the mcap library.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from fesrl.logging.mcap_log import STEP_TOPICS

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "fesrl_layout.json"
TAB_SCENARIOS = {"vertical arm": "vertical", "horizontal arm": "horizontal", "cycling": "cycling"}
STEP = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def log_episode(scenario: str, path: Path) -> Path:
    """A 1 s PID episode of ``scenario`` with the default experiment config, logged as ``fesrl eval`` logs it."""
    from hydra import compose, initialize_config_module

    from fesrl.control.pid import PidController
    from fesrl.runner.build import build_env
    from fesrl.runner.episodes import logged_episode, run_metadata

    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        cfg = compose("config", [f"scenario={scenario}", "controller=pid", "command=eval"])
    env = build_env(cfg)
    start = 40.0
    options = {"trajectory": np.array([[0.0, start], [1.0, start + 10.0]])}
    logged_episode(env, PidController(scenario, dt_s=env.dt), path, run_metadata(cfg), options=options)
    return path


def schemas(path: Path) -> dict[str, dict[str, Any]]:
    """``{topic: JSON schema}`` of an MCAP file, read with the mcap library."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    out = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema")
        out[channel.topic] = json.loads(schema.data)
    return out


def first_message(path: Path, topic: str) -> dict[str, Any]:
    with path.open("rb") as f:
        _, _, message = next(make_reader(f).iter_messages(topics=[topic]))
    return json.loads(message.data)


def resolve(path: str, topics: dict[str, dict[str, Any]]) -> tuple[str, list[str | int], dict[str, Any]]:
    """A Foxglove message path (``/topic.field[i].sub``) walked through the topic's JSON schema.

    Returns the topic, the steps and the schema of the value it names; fails the test where a step is missing.
    """
    topic = max((t for t in topics if path == t or path.startswith(t + ".")), key=len, default=None)
    assert topic is not None, f"{path}: no logged topic is a prefix (topics: {sorted(topics)})"
    rest, node, steps = path[len(topic) :], topics[topic], []
    position = 0
    while position < len(rest):
        match = STEP.match(rest, position)
        assert match is not None, f"{path}: cannot parse {rest[position:]!r}"
        position = match.end()
        if match.group(1) is not None:
            name = match.group(1)
            assert node.get("type") == "object" and name in node.get("properties", {}), f"{path}: no field {name}"
            assert name in node.get("required", []), f"{path}: {name} is not always present"
            node = node["properties"][name]
            steps.append(name)
        else:
            index = int(match.group(2))
            assert node.get("type") == "array", f"{path}: [{index}] on a non-array"
            assert index < node.get("minItems", 0), f"{path}: index {index} beyond the array's {node.get('minItems')}"
            node = node["items"]
            steps.append(index)
    return topic, steps, node


def series(panel: dict[str, Any]) -> Iterator[dict[str, Any]]:
    yield from panel["paths"]


def panel_ids(tree: str | dict[str, Any]) -> Iterator[str]:
    if isinstance(tree, str):
        yield tree
    else:
        yield from panel_ids(tree["first"])
        yield from panel_ids(tree["second"])


@pytest.fixture(scope="module")
def layout() -> dict[str, Any]:
    return json.loads(LAYOUT.read_text())


def test_layout_is_a_tab_per_scenario_of_plot_panels(layout: dict[str, Any]) -> None:
    tabs = layout["configById"][layout["layout"]]["tabs"]
    assert [tab["title"] for tab in tabs] == list(TAB_SCENARIOS)
    for tab in tabs:
        ids = list(panel_ids(tab["layout"]))
        assert len(ids) == 4 and all(i.startswith("Plot!") and i in layout["configById"] for i in ids)
    assert set(layout["configById"]) == {layout["layout"]} | {i for t in tabs for i in panel_ids(t["layout"])}


@pytest.mark.parametrize("tab_index", range(len(TAB_SCENARIOS)))
def test_every_path_of_a_tab_exists_in_its_scenarios_logged_schemas(
    layout: dict[str, Any], tab_index: int, tmp_path: Path
) -> None:
    tab = layout["configById"][layout["layout"]]["tabs"][tab_index]
    scenario = TAB_SCENARIOS[tab["title"]]
    log = log_episode(scenario, tmp_path / f"{scenario}.mcap")
    topics = schemas(log)
    assert set(STEP_TOPICS) <= set(topics)
    names = {"applied": first_message(log, "/fes/stimulation")["channel_names"],
             "fitness": first_message(log, "/fes/muscle")["muscle_names"]}  # fmt: skip
    covered: dict[str, set[str | int]] = {topic: set() for topic in STEP_TOPICS}
    for panel_id in panel_ids(tab["layout"]):
        panel = layout["configById"][panel_id]
        assert panel["paths"], f"{panel_id} plots nothing"
        for item in series(panel):
            assert item["enabled"] and item["timestampMethod"] == "receiveTime"
            topic, steps, node = resolve(item["value"], topics)
            assert node["type"] == "number", f"{item['value']} is not a number"
            if isinstance(steps[-1], int):  # per channel or per muscle: the label is that entry's name in the log
                assert item["label"] == names[str(steps[0])][steps[-1]], item
            covered[topic].add(steps[-1])
    # Everything the issue asks for is plotted: tracked value and target, every channel, every muscle, all terms.
    state = topics["/fes/state"]["properties"]
    tracked = "cadence_rpm" if scenario == "cycling" else "elbow_angle_deg"
    assert {tracked, "target"} <= covered["/fes/state"] and tracked in state["measured"]["properties"]
    assert covered["/fes/stimulation"] == set(range(len(names["applied"])))
    assert covered["/fes/muscle"] == set(range(len(names["fitness"])))
    terms = set(topics["/fes/reward"]["properties"]["terms"]["properties"])
    assert covered["/fes/reward"] == {"total"} | terms and "change" in terms
