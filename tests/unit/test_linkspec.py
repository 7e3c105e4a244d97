"""Connection strings as pymavlink writes them."""

from __future__ import annotations

import pytest

from swarmcore.errors import LinkSpecError
from swarmcore.linkspec import parse_link


@pytest.mark.parametrize(
    ("text", "kind", "host", "port"),
    [
        ("udpin:127.0.0.1:14540", "udpin", "127.0.0.1", 14540),
        ("udp:127.0.0.1:14550", "udpin", "127.0.0.1", 14550),
        ("udpout:127.0.0.1:14540", "udpout", "127.0.0.1", 14540),
        ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
        ("tcpin:localhost:5760", "tcpin", "localhost", 5760),
    ],
)
def test_socket_links(text: str, kind: str, host: str, port: int) -> None:
    spec = parse_link(text)
    assert (spec.kind, spec.host, spec.port) == (kind, host, port)
    assert spec.is_loopback


@pytest.mark.parametrize(
    ("text", "device", "baud"),
    [
        ("/dev/ttyACM0", "/dev/ttyACM0", 57600),
        ("/dev/ttyUSB0,921600", "/dev/ttyUSB0", 921600),
        ("serial:/dev/ttyS1:115200", "/dev/ttyS1", 115200),
    ],
)
def test_serial_links(text: str, device: str, baud: int) -> None:
    spec = parse_link(text)
    assert (spec.kind, spec.device, spec.baud) == ("serial", device, baud)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty"),
        ("udpin", "SCHEME:HOST:PORT"),
        ("bogus:1.2.3.4:5", "unknown scheme"),
        ("udpin:127.0.0.1", "HOST:PORT"),
        ("udpin:127.0.0.1:abc", "not a number"),
        ("udpin:127.0.0.1:70000", "outside"),
        ("udpin::14540", "no host"),
        ("udpout:bad host!:1", "not an address"),
        ("/dev/ttyUSB0,fast", "baud"),
    ],
)
def test_bad_links_say_why(text: str, reason: str) -> None:
    with pytest.raises(LinkSpecError, match=reason) as info:
        parse_link(text)
    assert "\n" not in str(info.value)


def test_validation_errors_are_one_line() -> None:
    from swarmcore.bus import BusConfig
    from swarmcore.errors import ConfigError

    with pytest.raises(ConfigError) as info:
        BusConfig.from_dict({"mode": "nonsense", "listen": ["x"]})
    text = str(info.value)
    assert "\n" not in text and "mode" in text and "listen" in text
