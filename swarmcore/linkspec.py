"""MAVLink connection strings, as pymavlink writes them.

    udpin:HOST:PORT    listen on HOST:PORT, answer whoever spoke (`udp:` is the same)
    udpout:HOST:PORT   send to HOST:PORT first (as PX4 SITL does); `udpbcast:` is refused
    tcp:HOST:PORT      connect to a TCP server (ArduPilot SITL listens on 5760)
    tcpin:HOST:PORT    be a TCP server
    serial:DEVICE:BAUD or DEVICE,BAUD or DEVICE (57600 baud)
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from typing import Literal

from swarmcore.errors import LinkSpecError

LinkKind = Literal["udpin", "udpout", "tcp", "tcpin", "serial"]

_ALIASES: dict[str, LinkKind] = {
    "udp": "udpin",
    "udpin": "udpin",
    "udpout": "udpout",
    "tcp": "tcp",
    "tcpin": "tcpin",
    "serial": "serial",
}
DEFAULT_BAUD = 57600


@dataclass(frozen=True, slots=True)
class LinkSpec:
    """A parsed connection string. `host`/`port` for sockets, `device`/`baud` for serial."""

    kind: LinkKind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    text: str = ""

    @property
    def is_loopback(self) -> bool:
        if self.kind == "serial":
            return False
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def _port(spec: str, text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise LinkSpecError(spec, f"port {text!r} is not a number") from None
    if not 0 < port < 65536:
        raise LinkSpecError(spec, f"port {port} is outside 1..65535")
    return port


def _host(spec: str, text: str) -> str:
    if not text:
        raise LinkSpecError(spec, "no host (write e.g. udpin:127.0.0.1:14540)")
    if text in ("localhost", "0.0.0.0"):
        return text
    try:
        ipaddress.ip_address(text)
    except ValueError:
        allowed = set("abcdefghijklmnopqrstuvwxyz0123456789-.")
        if not set(text.lower()) <= allowed:
            raise LinkSpecError(spec, f"host {text!r} is not an address or host name") from None
    return text


def _serial(spec: str, device: str, baud_text: str | None) -> LinkSpec:
    if not device:
        raise LinkSpecError(spec, "no serial device")
    baud = DEFAULT_BAUD
    if baud_text is not None:
        try:
            baud = int(baud_text)
        except ValueError:
            raise LinkSpecError(spec, f"baud rate {baud_text!r} is not a number") from None
        if baud <= 0:
            raise LinkSpecError(spec, f"baud rate {baud} must be positive")
    return LinkSpec("serial", device=device, baud=baud, text=spec)


def parse_link(spec: str) -> LinkSpec:
    """Parse a pymavlink-style connection string; LinkSpecError says what is wrong in one line."""
    text = spec.strip()
    if not text:
        raise LinkSpecError(spec, "empty connection string")
    if text.startswith("/") or text.upper().startswith("COM"):
        device, _, baud = text.partition(",")
        return _serial(spec, device, baud or None)
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise LinkSpecError(spec, "expected SCHEME:HOST:PORT, e.g. udpin:127.0.0.1:14540")
    kind = _ALIASES.get(scheme.lower())
    if kind is None:
        known = ", ".join(sorted(_ALIASES))
        raise LinkSpecError(spec, f"unknown scheme {scheme!r} (known: {known})")
    if kind == "serial":
        device, _, baud = rest.rpartition(":") if rest.count(":") else (rest, "", "")
        return _serial(spec, device, baud or None)
    host, sep, port = rest.rpartition(":")
    if not sep:
        raise LinkSpecError(spec, "expected HOST:PORT after the scheme")
    return LinkSpec(kind, host=_host(spec, host), port=_port(spec, port), text=spec)
