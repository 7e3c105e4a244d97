"""Operating commands: start times and keys (pure parts)."""

from __future__ import annotations

import pytest

from groundstation.operate import command_keys, command_message, start_message, start_time
from swarmcore.errors import ConfigError
from swarmcore.wire import Channel, CommandKind, Keys, WireDecoder, encode


def test_start_time_now_at_in() -> None:
    assert start_time(None, None, 1000.0) == 1000.0
    assert start_time(1234.5, None, 1000.0) == 1234.5
    assert start_time(None, 30.0, 1000.0) == 1030.0
    with pytest.raises(ConfigError, match="not both"):
        start_time(1.0, 2.0, 1000.0)
    with pytest.raises(ConfigError):
        start_time(None, -1.0, 1000.0)


def test_keys_broadcast_or_per_drone() -> None:
    keys = Keys("m1")
    assert command_keys(keys, []) == ["sar/m1/cmd"]
    assert command_keys(keys, [3, 1, 3]) == ["sar/m1/drone/1/cmd", "sar/m1/drone/3/cmd"]


def test_messages_pass_the_decoder_on_the_command_keys() -> None:
    keys = Keys("m1")
    decoder = WireDecoder(keys)
    start = start_message(1.7e9)
    abort = command_message(CommandKind.ABORT, "smoke")
    assert decoder.decode(keys.broadcast_cmd, encode(start)) == start
    assert decoder.decode(keys.drone(2, Channel.CMD), encode(abort)) == abort
    assert command_message(CommandKind.RETURN, "x" * 900).reason == "x" * 500
