"""YAML files into models: one-line errors for every way a file can be wrong."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.config import load_config
from companion.perception.detector import DetectionScenario
from swarmcore.bus import BusConfig
from swarmcore.errors import ConfigError


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("a: [1, 2\nb: : :\n", "cannot read"),  # a YAML error spans several lines
        ("- just\n- a list\n", "is not a mapping"),
        ("mode: teleport\n", "bad bus configuration"),
    ],
)
def test_bad_files_are_one_line_errors(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    for load in (BusConfig.from_file, DetectionScenario.from_file,
                 lambda p: load_config(p, {"sysid": 1, "link": "udpin:127.0.0.1:14540"})):
        with pytest.raises(ConfigError) as info:
            load(path)
        message = str(info.value)
        assert "\n" not in message
        assert str(path) in message or message.startswith("bad ")
    with pytest.raises(ConfigError, match=words):
        BusConfig.from_file(path)


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"cannot read detection scenario .*nope\.yaml"):
        DetectionScenario.from_file(tmp_path / "nope.yaml")


def test_an_empty_companion_configuration_is_the_defaults(tmp_path: Path) -> None:
    path = tmp_path / "empty.yaml"
    path.write_text("")
    config = load_config(path, {"sysid": 3, "link": "udpin:127.0.0.1:14540"})
    assert config.sysid == 3
