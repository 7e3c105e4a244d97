"""The companion's configuration: a YAML file, then command-line flags, then `--set key=value`.

    sysid: 1
    link: /dev/ttyAMA0,921600          # the autopilot (pymavlink connection string)
    plan: /var/lib/sar/plan            # a plan directory (plan.yaml) or file
    log_dir: /var/log/sar
    state_dir: /var/lib/sar/state      # patrol progress across a swap (default LOG_DIR/state)
    battery_capacity_mah: 3300         # the autopilot's BATT_CAPACITY; absent: inferred
    signing_key_file: /etc/sar/mavlink.key   # 32-byte key as 64 hex digits; absent: no signing
    node_key_file: /etc/sar/node.key         # droneN_x25519.key: tags what this drone publishes
    gs_key_file: /etc/sar/gs_ed25519.pub     # trust only this ground station (else: pin the first)
    scenario: null                     # simulated detector scenario (simulation only)
    wait_for_start: false              # true: wait for a MissionStart from the ground station
    control_rate_hz: 20
    envelope:                          # the vehicle's velocity envelope (companion.motion)
      max_horizontal_m_s: 8.0
      max_up_m_s: 2.5
      max_down_m_s: 1.5
      max_yaw_rate_rad_s: 1.0
    mission:                           # overrides of companion.mission.types.MissionConfig
      identify_hold_s: 10
    bus:                               # zenoh (swarmcore.bus.BusConfig); default: loopback only
      mode: peer
      listen: [tcp/0.0.0.0:7447]
      multicast_scouting: true
      multicast_interface: wlan0

Defaults never leave the machine: the bus listens on 127.0.0.1 with multicast scouting off.
Field settings come from a file (see deploy/).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator

from companion.motion import VelocityEnvelope
from swarmcore.bus import BusConfig
from swarmcore.errors import ConfigError
from swarmcore.linkspec import parse_link
from swarmcore.yamlfile import read_mapping, validated

if TYPE_CHECKING:
    from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey


class AgentConfig(BaseModel):
    """Everything one companion needs besides its plan. Times in seconds, rates in Hz."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    sysid: int = Field(ge=1, le=255, description="MAVLink system id of this drone's autopilot")
    link: str = Field(description="the autopilot link, e.g. udpin:127.0.0.1:14540")
    plan: Path | None = Field(default=None, description="plan directory or plan.yaml")
    log_dir: Path = Field(default=Path("logs"), description="flight log and .tlog go here")
    state_dir: Path | None = Field(
        default=None,
        description="where the patrol's progress is kept across a battery swap or a restart "
        "(progress_drone<N>.json); default LOG_DIR/state",
    )
    battery_capacity_mah: float | None = Field(
        default=None, gt=0.0,
        description="the pack's capacity (the autopilot's BATT_CAPACITY / BAT1_CAPACITY); "
        "absent: inferred from the consumed and remaining charge the autopilot reports",
    )
    signing_key_file: Path | None = Field(
        default=None, description="MAVLink 2 signing key (64 hex digits); absent: unsigned"
    )
    gs_key_file: Path | None = Field(
        default=None,
        description="the ground station's public key (gs_ed25519.pub): trust only it for plans "
        "and commands; absent: the plan's, or the one pinned with the first plan (swarmcore.auth)",
    )
    node_key_file: Path | None = Field(
        default=None,
        description="this drone's node key (droneN_x25519.key, `groundstation keys add-drone`, "
        "0600): it tags what the drone publishes (swarmcore.nodeauth); default "
        "$XDG_CONFIG_HOME/sar-swarm/drone<sysid>_x25519.key",
    )
    scenario: Path | None = Field(
        default=None, description="simulated detector scenario (YAML); absent: no detector"
    )
    wait_for_start: bool = Field(
        default=False, description="wait for a MissionStart from the ground station"
    )
    control_rate_hz: float = Field(default=20.0, gt=1.0, le=100.0)
    state_rate_hz: float = Field(default=10.0, gt=0.0, le=50.0)
    peer_stale_after_s: float = Field(default=2.0, gt=0.0)
    ready_timeout_s: float = Field(default=120.0, gt=0.0, description="vehicle readiness wait")
    takeoff_altitude_m: float | None = Field(
        default=None, gt=0.0, description="takeoff altitude; default: the plan's altitude"
    )
    max_control_retakes: int = Field(
        default=3,
        ge=0,
        description="times (per control_retake_window_s) the agent takes back OFFBOARD/GUIDED "
        "after the autopilot's own failsafe hold (a gap in the setpoint stream); a pilot's "
        "mode change is never fought",
    )
    control_retake_window_s: float = Field(default=60.0, gt=0.0)
    link_lost_exit_s: float = Field(
        default=120.0,
        gt=0.0,
        description="the agent ends after this long without its vehicle (link lost)",
    )
    detector_seed: int | None = Field(default=None, description="simulated detector seed")
    exit_when_landed: bool = Field(default=True, description="stop the agent after landing")
    envelope: VelocityEnvelope = Field(
        default_factory=VelocityEnvelope,
        description="the vehicle's velocity envelope (m/s, rad/s): the controller saturates "
        "against it with its priorities; keep it inside the autopilot's own limits",
    )
    bus: BusConfig = Field(default_factory=BusConfig)
    mission: dict[str, float | int | bool] = Field(
        default_factory=dict,
        description="overrides of the mission logic's parameters (companion.mission.types."
        "MissionConfig fields, e.g. identify_hold_s: 10)",
    )

    @field_validator("link")
    @classmethod
    def _check_link(cls, link: str) -> str:
        parse_link(link)  # LinkSpecError (a ConfigError) says what is wrong
        return link

    @property
    def progress_dir(self) -> Path:
        return self.state_dir if self.state_dir is not None else self.log_dir / "state"

    def gs_key(self) -> str | None:
        """The ground station's public key (hex) from `gs_key_file`, None without one;
        ConfigError (one line) if it cannot be read or is not a key."""
        from swarmcore.auth import read_public_key

        return None if self.gs_key_file is None else read_public_key(self.gs_key_file)

    def node_key_path(self) -> Path:
        from swarmcore.auth import default_key_dir
        from swarmcore.nodeauth import node_key_name

        if self.node_key_file is not None:
            return self.node_key_file
        return default_key_dir() / node_key_name(self.sysid)

    def node_key(self) -> X25519PrivateKey:
        """This drone's node key; ConfigError (one line) if missing, malformed or exposed."""
        from swarmcore.nodeauth import load_node_key

        return load_node_key(self.node_key_path())

    def signing_key(self) -> bytes | None:
        """The MAVLink signing key; ConfigError if the file is unreadable, malformed or open to
        group or others (swarmcore.mavlink.read_signing_key_file)."""
        from swarmcore.mavlink.signing import read_signing_key_file

        if self.signing_key_file is None:
            return None
        return read_signing_key_file(self.signing_key_file)


def _set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    node = data
    *parents, leaf = dotted.split(".")
    for name in parents:
        child = node.setdefault(name, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {name} is not a section")
        node = child
    node[leaf] = value


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """`--set key=value` items (dotted keys for sections; values parsed as YAML scalars)."""
    data: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            value = yaml.safe_load(text) if text else ""
        except yaml.YAMLError:
            value = text
        _set_path(data, key.strip(), value)
    return data


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def load_config(
    path: Path | None, flags: dict[str, Any], overrides: list[str] | None = None
) -> AgentConfig:
    """The file (if any), then the flags that were given (not None), then `--set` items."""
    data = read_mapping(path, "configuration", empty_ok=True) if path is not None else {}
    data = _merge(data, {k: v for k, v in flags.items() if v is not None})
    data = _merge(data, parse_overrides(overrides or []))
    return validated(AgentConfig, data, "configuration")
